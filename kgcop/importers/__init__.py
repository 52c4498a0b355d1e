"""Maps people already have, as kgcop semantic maps (GeoJSON): :mod:`kgcop.importers.lanelet2`."""
