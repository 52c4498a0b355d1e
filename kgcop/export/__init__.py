"""The behavior map in the formats of the tools robots already run on.

* :mod:`kgcop.export.nav2` — Nav2 costmap-filter masks (keepout and speed) with their map YAML and the
  ``CostmapFilterInfoServer`` / costmap parameters;
* :mod:`kgcop.export.vda5050` — a VDA 5050 3.0 zone set (BLOCKED, SPEED_LIMIT, DIRECTED, PENALTY zones),
  checked against the JSON Schema shipped in ``kgcop/schemas/vda5050-zoneset.schema.json``.

Both start from :func:`kgcop.export.snapshot.take_snapshot`: the behavior map built by
:func:`kgcop.assembly.build_behavior_map` for one robot pose and destination, with what each BA does
read from the control knowledge (its EB control's functions), never from the EB's name. Every BA is either
exported or named in the export report with the reason it has no equivalent (directions and priorities in
Nav2, stop areas everywhere). ``kgcop export nav2|vda5050`` is the command line.
"""
