# The bad-input corpus of issue 7, item 3: one file per case, run by tests/test_corpus.py.
#
# Every case must end with its exit code (1: read but not conforming, 2: unreadable or refused) and a
# message that contains every one of its words: the place (file, line and column, node, or YAML path) and
# what is wrong; never a traceback, a hang or a network access.
#
#   file      path below tests/corpus/
#   run       validate: `kgcop validate FILE [with...]` (text and --format json)
#             scenario: kgcop.sim.scenario.load_scenario(FILE)
#   exit      expected exit code (KgcopError.exit_code for scenario cases)
#   words     strings the message must contain (the file name is checked in addition)
#   covers    entries of the issue's list this case covers (tests/test_corpus.py::REQUIRED)
#   what      the mistake, in words
#   with      optional: more files validated together (valid files in scenarios/support/)
#   generate  optional: made at test time in tmp_path by tests/test_corpus.py::GENERATORS, not committed
#
# scenarios/support/ holds valid files (a map, behaviors, a scenario) that the cases refer to; it lies in the
# scenarios' folder because a scenario may name files in its own folder only (issue 13).
cases:
  - file: rdf/turtle_unterminated_string.ttl
    run: validate
    exit: 2
    words: ["line 6, column", "newline found in string literal"]
    covers: [malformed-turtle]
    what: "a string literal whose closing quote is missing"
  - file: rdf/turtle_missing_final_dot.ttl
    run: validate
    exit: 2
    words: ["line 7", "at the end of the file", "EOF found after object"]
    covers: [malformed-turtle]
    what: "the last statement has no closing '.'"
  - file: rdf/turtle_unbound_prefix.ttl
    run: validate
    exit: 2
    words: ["line 6, column 21", "Prefix \"ex:\" not bound"]
    covers: [malformed-turtle]
    what: "a prefix that is never declared"
  - file: rdf/turtle_bad_escape.ttl
    run: validate
    exit: 2
    words: ["line 6, column", "bad escape"]
    covers: [malformed-turtle]
    what: "a Windows path written into a string (\\d is not a valid escape)"
  - file: rdf/turtle_unterminated_iri.ttl
    run: validate
    exit: 2
    words: ["line 6", "unterminated URI reference"]
    covers: [malformed-turtle]
    what: "an IRI without its closing '>'"
  - file: rdf/turtle_n3_rule.ttl
    run: validate
    exit: 2
    words: ["line 6, column 1", "Turtle syntax error"]
    covers: [malformed-turtle]
    what: "Notation3 (a rule with formulas) is not Turtle"
  - file: rdf/turtle_sparql_in_file.ttl
    run: validate
    exit: 2
    words: ["line 6", "Turtle syntax error"]
    covers: [malformed-turtle, sparql-service]
    what: "a SPARQL query with SERVICE pasted into a Turtle file is a syntax error, never executed"
  - file: rdf/turtle_ill_typed_double.ttl
    run: validate
    exit: 2
    words: ["node SB_x", "'1,5' is not a valid xsd:double"]
    covers: [malformed-turtle]
    what: "a decimal comma in a typed literal"
  - file: rdf/turtle_huge_integer.ttl
    run: validate
    exit: 2
    words: ["Turtle could not be parsed", "4300 digits"]
    covers: [malformed-turtle]
    what: "an integer literal of 5000 digits"
  - file: rdf/turtle_deep_nesting.ttl
    run: validate
    exit: 2
    words: ["Turtle nesting", "too deep"]
    covers: [malformed-turtle, deep-nesting]
    what: "blank nodes nested 20,000 deep ([ kg:p [ kg:p ... ] ])"
    generate: turtle_deep_nesting
  - file: rdf/jsonld_trailing_comma.jsonld
    run: validate
    exit: 2
    words: ["line 4, column 2", "JSON syntax error"]
    covers: [malformed-jsonld]
    what: "a trailing comma after the last node"
  - file: rdf/jsonld_single_quotes.jsonld
    run: validate
    exit: 2
    words: ["line 1, column 2", "JSON syntax error"]
    covers: [malformed-jsonld]
    what: "JavaScript-style single quotes"
  - file: rdf/jsonld_truncated.jsonld
    run: validate
    exit: 2
    words: ["JSON syntax error"]
    covers: [malformed-jsonld]
    what: "a download cut off in the middle"
  - file: rdf/jsonld_id_not_string.jsonld
    run: validate
    exit: 2
    words: ["@id 7 is not a name"]
    covers: [malformed-jsonld]
    what: "a number as @id (JSON-LD would silently drop the node)"
  - file: rdf/jsonld_type_not_string.jsonld
    run: validate
    exit: 2
    words: ["node SA_wall", "@type", "is not a class name"]
    covers: [malformed-jsonld]
    what: "an object as @type (JSON-LD would silently drop it)"
  - file: rdf/jsonld_graph_not_array.jsonld
    run: validate
    exit: 1
    words: ["holds no statements"]
    covers: [malformed-jsonld, empty-file]
    what: "\"@graph\" given a string: JSON-LD reads nothing"
  - file: rdf/jsonld_bad_value_object.jsonld
    run: validate
    exit: 2
    words: ["node SB_x", "'fast' is not a valid xsd:double"]
    covers: [malformed-jsonld]
    what: "a typed value object whose value is not of its type"
  - file: rdf/jsonld_huge_integer.jsonld
    run: validate
    exit: 2
    words: ["a number has more than 4300 digits"]
    covers: [malformed-jsonld]
    what: "an integer of 5000 digits"
  - file: rdf/jsonld_deep_arrays.jsonld
    run: validate
    exit: 2
    words: ["JSON nesting is too deep"]
    covers: [malformed-jsonld, deep-nesting]
    what: "arrays nested 100,000 deep"
    generate: jsonld_deep_arrays
  - file: rdf/jsonld_deep_nodes.jsonld
    run: validate
    exit: 2
    words: ["JSON nesting is too deep"]
    covers: [malformed-jsonld, deep-nesting]
    what: "node objects nested 400 deep (fine for the JSON parser, too deep for JSON-LD expansion)"
    generate: jsonld_deep_nodes
  - file: rdf/jsonld_list_1e6.jsonld
    run: validate
    exit: 2
    words: ["more than 100000 statements"]
    covers: [huge-file, long-list]
    what: "EB_parameter_value with 1,000,000 items (3 MB): refused after 100,000 statements, not parsed for minutes"
    generate: jsonld_list_1e6
  - file: rdf/ctx_remote_in_list.jsonld
    run: validate
    exit: 2
    words: ["'https://example.org/more-context.jsonld' is remote", "never fetches"]
    covers: [context-remote]
    what: "the bundled context followed by a remote one in a @context array"
  - file: rdf/ctx_remote_in_node.jsonld
    run: validate
    exit: 2
    words: ["'http://192.0.2.7/ctx.jsonld' is remote"]
    covers: [context-remote]
    what: "a remote @context on one node inside @graph"
  - file: rdf/ctx_remote_in_included.jsonld
    run: validate
    exit: 2
    words: ["'https://example.org/inc.jsonld' is remote"]
    covers: [context-remote]
    what: "a remote @context inside an @included block"
  - file: rdf/ctx_remote_protocol_relative.jsonld
    run: validate
    exit: 2
    words: ["'//example.org/ctx.jsonld' is remote"]
    covers: [context-remote]
    what: "a protocol-relative context IRI"
  - file: rdf/ctx_file_url.jsonld
    run: validate
    exit: 2
    words: ["'file:///etc/passwd'", "never fetches"]
    covers: [context-relative]
    what: "a file: URL as @context (would read a local file)"
  - file: rdf/ctx_relative_sibling.jsonld
    run: validate
    exit: 2
    words: ["'../support/lab.geojson' is relative (another file)"]
    covers: [context-relative]
    what: "a relative @context naming an existing file of the corpus (which must not be opened)"
  - file: rdf/ctx_relative_type_scoped.jsonld
    run: validate
    exit: 2
    words: ["'behavior-context.jsonld' is relative"]
    covers: [context-relative]
    what: "a type-scoped context in an inline context refers to another file"
  - file: rdf/ctx_cyclic_a.jsonld
    run: validate
    exit: 2
    words: ["'ctx_cyclic_b.jsonld' is relative"]
    covers: [context-cyclic]
    what: "two documents whose contexts name each other (a -> b -> a); validating a must not open b"
  - file: rdf/ctx_cyclic_b.jsonld
    run: validate
    exit: 2
    words: ["'ctx_cyclic_a.jsonld' is relative"]
    covers: [context-cyclic]
    what: "the other half of the a -> b -> a context cycle"
  - file: rdf/ctx_import_in_list.jsonld
    run: validate
    exit: 2
    words: ["@import", "refused"]
    covers: [context-remote]
    what: "an inline context that @imports a remote one"
  - file: rdf/owl_imports_anonymous.ttl
    run: validate
    exit: 2
    words: ["owl:imports https://example.org/extra.ttl", "refused"]
    covers: [owl-imports]
    what: "owl:imports on an anonymous ontology node"
  - file: rdf/owl_imports_local_file.ttl
    run: validate
    exit: 2
    words: ["node behaviors", "owl:imports file:///etc/passwd"]
    covers: [owl-imports]
    what: "owl:imports of a local file"
  - file: rdf/owl_imports_in_geojson.geojson
    run: validate
    exit: 2
    words: ["node L1", "owl:imports https://example.org/ontology.ttl"]
    covers: [owl-imports]
    what: "owl:imports smuggled into a GeoJSON feature's properties"
  - file: rdf/sparql_service_constraint.ttl
    run: validate
    exit: 2
    words: ["node NoFastDriving", "SHACL statement", "sh:sparql"]
    covers: [sparql-service]
    what: "a SHACL-SPARQL constraint whose query calls SERVICE (prefix spelled 'shacl:')"
  - file: rdf/sparql_service_target.ttl
    run: validate
    exit: 2
    words: ["node (anonymous node)", "SHACL statement (sh:target [ ... ])"]
    covers: [sparql-service]
    what: "a SHACL SPARQL-based target with SERVICE, on an anonymous shape"
  - file: rdf/sparql_service_rule.jsonld
    run: validate
    exit: 2
    words: ["node ExpandRule", "SHACL statement"]
    covers: [sparql-service]
    what: "a SHACL SPARQL rule with SERVICE, in JSON-LD"
  - file: rdf/xml_billion_laughs.owl
    run: validate
    exit: 2
    words: [".owl files (RDF/XML, OWL/XML) are refused", "entity expansion"]
    covers: [rdfxml-entities]
    what: "the billion-laughs entity expansion in an .owl file"
  - file: rdf/xml_billion_laughs_bom.ttl
    run: validate
    exit: 2
    words: ["contains XML", "entity expansion"]
    covers: [rdfxml-entities, bom]
    what: "billion laughs named .ttl, behind a byte order mark and blank lines"
  - file: rdf/xml_doctype_only.jsonld
    run: validate
    exit: 2
    words: ["contains XML"]
    covers: [rdfxml-entities]
    what: "a DTD with an external entity (XXE) in a .jsonld file"
  - file: rdf/oversize.ttl
    run: validate
    exit: 2
    words: ["larger than the limit of 33554432 bytes"]
    covers: [huge-file]
    what: "a 32 MiB + 1 byte Turtle file (sparse, made at test time): refused unread"
    generate: oversize
  - file: rdf/oversize.geojson
    run: validate
    exit: 2
    words: ["larger than the limit of 33554432 bytes"]
    covers: [huge-file]
    what: "a 32 MiB + 1 byte GeoJSON file (sparse, made at test time): refused unread"
    generate: oversize
  - file: rdf/too_many_statements.ttl
    run: validate
    exit: 2
    words: ["more than 100000 statements"]
    covers: [huge-file]
    what: "100,001 distinct statements in 4 MB of Turtle: under the byte limit, refused after 100,000 statements"
    generate: too_many_statements
  - file: rdf/empty.ttl
    run: validate
    exit: 2
    words: ["the file is empty"]
    covers: [empty-file]
    what: "a 0-byte file"
  - file: rdf/whitespace_only.jsonld
    run: validate
    exit: 2
    words: ["the file is empty"]
    covers: [empty-file]
    what: "only blank lines and a BOM"
  - file: rdf/comments_only.ttl
    run: validate
    exit: 1
    words: ["holds no statements"]
    covers: [empty-file]
    what: "prefixes and comments, no statement"
  - file: rdf/wrong_namespace.ttl
    run: validate
    exit: 1
    words: ["none of the 2 statement(s)", "kgcop vocabulary"]
    covers: [careless]
    what: "kg: bound to http://w3id.org/kgcop# (http, not https): kgcop would ignore every statement"
  - file: rdf/bom_crlf.ttl
    run: validate
    exit: 1
    words: ["line 7", "node SB_crlf", "EB_stpo", "did you mean EB_stop"]
    covers: [bom, crlf]
    what: "saved by a Windows editor: BOM and CRLF line ends (the line number must still be right)"
  - file: rdf/bom_crlf.jsonld
    run: validate
    exit: 1
    words: ["line 3", "node SB_2", "unknown intention", "Hurry"]
    covers: [bom, crlf]
    what: "JSON-LD with BOM and CRLF; the unknown intention is on line 3"
  - file: rdf/utf16.ttl
    run: validate
    exit: 2
    words: ["line 1, column 1", "not valid UTF-8"]
    covers: [careless]
    what: "saved as UTF-16 by a Windows editor"
  - file: rdf/latin1.ttl
    run: validate
    exit: 2
    words: ["line 6", "not valid UTF-8 text (byte 0xfc)"]
    covers: [careless]
    what: "saved as Latin-1 (a u-umlaut on line 6)"
  - file: rdf/binary_png.ttl
    run: validate
    exit: 2
    words: ["line 1, column 1", "not valid UTF-8 text (byte 0x89)"]
    covers: [binary-garbage]
    what: "a PNG image saved as .ttl"
  - file: rdf/binary_gzip.geojson
    run: validate
    exit: 2
    words: ["not valid UTF-8 text (byte 0x8b)"]
    covers: [binary-garbage]
    what: "a gzip-compressed map not unpacked"
  - file: rdf/nul_bytes.jsonld
    run: validate
    exit: 2
    words: ["JSON syntax error"]
    covers: [binary-garbage]
    what: "NUL bytes (valid UTF-8) in JSON"
  - file: rdf/behaviors.ttl.txt
    run: validate
    exit: 2
    words: ["unknown file type '.txt'"]
    covers: [careless]
    what: "a behaviors file saved with .txt appended by an editor"
  - file: rdf/fifo.ttl
    run: validate
    exit: 2
    words: ["not a regular file"]
    covers: [careless]
    what: "a named pipe (made at test time): must be refused, not read forever"
    generate: fifo
  - file: rdf/directory.jsonld
    run: validate
    exit: 2
    words: ["not a regular file"]
    covers: [careless]
    what: "a folder whose name ends in .jsonld (made at test time)"
    generate: directory
  - file: rdf/missing.geojson
    run: validate
    exit: 2
    words: ["no such file"]
    covers: [missing-file]
    what: "a file that does not exist (named at test time, never created)"
    generate: missing
  - file: rdf/ctx_in_context_object.jsonld
    run: validate
    exit: 2
    words: ["'https://example.org/c' is remote", "never fetches"]
    covers: [context-remote]
    what: "an @context key inside the context object (found by the fuzz test: rdflib fetched it)"
  - file: rdf/ctx_in_context_propagate.jsonld
    run: validate
    exit: 2
    words: ["'https://example.org/p.jsonld' is remote"]
    covers: [context-remote]
    what: "an inline context with @propagate and a nested remote @context (rdflib fetched it)"
  - file: rdf/ctx_in_context_included.jsonld
    run: validate
    exit: 2
    words: ["'http://192.0.2.3/ctx' is remote"]
    covers: [context-remote]
    what: "a context object nesting a remote @context, on an @included node (rdflib fetched it)"
  - file: rdf/jsonld_key_not_keyword.jsonld
    run: validate
    exit: 2
    words: ["'kg:@`d' is not a valid IRI", "JSON-LD keyword"]
    covers: [malformed-jsonld]
    what: "\"@id\" with a flipped byte (\"@`d\"): an invalid IRI that crashed pyshacl (found by the fuzz test)"
  - file: rdf/turtle_iri_with_space.ttl
    run: validate
    exit: 2
    words: ["node SB_x", "'EB stop' is not a valid IRI"]
    covers: [malformed-turtle]
    what: "an IRI with a space (rdflib accepts it with a warning)"
  - file: geometry/wkt_nan_point.ttl
    run: validate
    exit: 1
    words: ["node G1", "NaN or infinite"]
    covers: [geometry-nan]
    what: "a goal at a NaN position"
  - file: geometry/wkt_infinity.ttl
    run: validate
    exit: 1
    words: ["node W1", "NaN or infinite"]
    covers: [geometry-infinite]
    what: "a wall with an infinite vertex"
  - file: geometry/wkt_overflow.ttl
    run: validate
    exit: 1
    words: ["node W1", "NaN or infinite"]
    covers: [geometry-infinite]
    what: "a number that overflows to infinity (1e999)"
  - file: geometry/wkt_huge_coordinates.ttl
    run: validate
    exit: 1
    words: ["node W1", "coordinates of 1e+12 m or more"]
    covers: [geometry-infinite]
    what: "finite but absurd coordinates (1e308 m): the area overflows to infinity"
  - file: geometry/wkt_bowtie_lane.ttl
    run: validate
    exit: 1
    words: ["node L1", "self-intersecting at (5, 1.25)"]
    covers: [geometry-self-intersecting]
    what: "a lane drawn as a bow tie"
  - file: geometry/wkt_multipolygon_overlap.ttl
    run: validate
    exit: 1
    words: ["node FA1", "self-intersecting"]
    covers: [geometry-self-intersecting]
    what: "a multipolygon whose parts overlap"
  - file: geometry/wkt_hole_outside_shell.ttl
    run: validate
    exit: 1
    words: ["node W1", "polygon is invalid", "Hole lies outside shell"]
    covers: [geometry-self-intersecting]
    what: "a hole outside its polygon"
  - file: geometry/wkt_empty.ttl
    run: validate
    exit: 1
    words: ["node W1", "geometry is empty"]
    covers: [geometry-empty]
    what: "an empty polygon"
  - file: geometry/wkt_empty_string.ttl
    run: validate
    exit: 1
    words: ["node W1", "not valid WKT"]
    covers: [geometry-empty]
    what: "an empty WKT string"
  - file: geometry/wkt_point_empty.ttl
    run: validate
    exit: 1
    words: ["node G1", "geometry is empty"]
    covers: [geometry-empty]
    what: "an empty point"
  - file: geometry/wkt_collinear.ttl
    run: validate
    exit: 1
    words: ["node W1", "area is zero (its vertices are collinear)"]
    covers: [geometry-degenerate]
    what: "a polygon whose vertices lie on a line (zero area)"
  - file: geometry/wkt_one_point_repeated.ttl
    run: validate
    exit: 1
    words: ["node W1", "fewer than 3 distinct vertices"]
    covers: [geometry-degenerate]
    what: "a polygon of one point repeated"
  - file: geometry/wkt_line_one_point.ttl
    run: validate
    exit: 1
    words: ["node W1", "fewer than 2 distinct vertices"]
    covers: [geometry-degenerate]
    what: "a line of one point repeated"
  - file: geometry/wkt_unclosed_ring.ttl
    run: validate
    exit: 1
    words: ["node W1", "not valid WKT"]
    covers: [geometry-degenerate]
    what: "a ring whose last vertex is not the first"
  - file: geometry/wkt_geometry_collection.ttl
    run: validate
    exit: 1
    words: ["node W1", "not supported"]
    covers: [geometry-degenerate]
    what: "a geometry collection"
  - file: geometry/wkt_deep_collection.ttl
    run: validate
    exit: 2
    words: ["node W1", "nested more than 16 parentheses deep"]
    covers: [geometry-degenerate, deep-nesting]
    what: "GEOMETRYCOLLECTION nested 100,000 deep (2 MB): GEOS crashed the process (validate and behavior-map) parsing it"
    generate: wkt_deep_collection
  - file: geometry/wkt_nested_collection.ttl
    run: validate
    exit: 1
    words: ["node W1", "nested too deeply for a map geometry"]
    covers: [geometry-degenerate]
    what: "geometry collections inside one another"
  - file: geometry/wkt_crs_prefix.ttl
    run: validate
    exit: 1
    words: ["node G1", "coordinate reference system"]
    covers: [geometry-degenerate]
    what: "a WGS84 point instead of map metres"
  - file: geometry/wkt_untyped.ttl
    run: validate
    exit: 1
    words: ["node W1", "not typed geo:wktLiteral"]
    covers: [geometry-degenerate]
    what: "a WKT string without ^^geo:wktLiteral"
  - file: geometry/wkt_garbage_after.ttl
    run: validate
    exit: 1
    words: ["node W1", "not valid WKT"]
    covers: [geometry-degenerate]
    what: "text after the end of the geometry"
  - file: geometry/geojson_nan_literal.geojson
    run: validate
    exit: 1
    words: ["node P1", "NaN or infinite"]
    covers: [geometry-nan]
    what: "a JSON NaN coordinate (accepted by Python's json)"
  - file: geometry/geojson_overflow.geojson
    run: validate
    exit: 1
    words: ["node P1", "NaN or infinite"]
    covers: [geometry-infinite]
    what: "a coordinate of 1e400, which JSON reads as infinity"
  - file: geometry/geojson_huge_coordinates.geojson
    run: validate
    exit: 1
    words: ["node W1", "coordinates of 1e+12 m or more"]
    covers: [geometry-infinite]
    what: "coordinates of 1e300 m"
  - file: geometry/geojson_bowtie_multipolygon.geojson
    run: validate
    exit: 1
    words: ["node FA1", "self-intersecting at (1, 1)"]
    covers: [geometry-self-intersecting]
    what: "a multipolygon one of whose parts is a bow tie"
  - file: geometry/geojson_empty_coordinates.geojson
    run: validate
    exit: 1
    words: ["node W1", "Polygon coordinates must be a non-empty list of rings"]
    covers: [geometry-empty]
    what: "a polygon without rings"
  - file: geometry/geojson_empty_ring.geojson
    run: validate
    exit: 1
    words: ["node W1", "not valid WKT"]
    covers: [geometry-empty]
    what: "a polygon with an empty ring"
  - file: geometry/geojson_empty_point.geojson
    run: validate
    exit: 1
    words: ["node G1", "not valid GeoJSON", "position [] is not a list of 2 or 3 numbers"]
    covers: [geometry-empty]
    what: "a point without coordinates"
  - file: geometry/geojson_degenerate_ring.geojson
    run: validate
    exit: 1
    words: ["node W1", "fewer than 3 distinct vertices"]
    covers: [geometry-degenerate]
    what: "a ring of one point repeated"
  - file: geometry/geojson_unclosed_ring.geojson
    run: validate
    exit: 1
    words: ["node W1", "closed linestring"]
    covers: [geometry-degenerate]
    what: "a ring whose last vertex is not the first"
  - file: geometry/geojson_string_coordinates.geojson
    run: validate
    exit: 1
    words: ["node W1", "coordinate '0' is not a number"]
    covers: [geometry-degenerate]
    what: "coordinates written as strings"
  - file: geometry/geojson_boolean_coordinate.geojson
    run: validate
    exit: 1
    words: ["node W1", "coordinate True is not a number"]
    covers: [geometry-degenerate]
    what: "a boolean coordinate"
  - file: geometry/geojson_circle.geojson
    run: validate
    exit: 1
    words: ["node P1", "unsupported GeoJSON geometry type 'Circle'"]
    covers: [geometry-degenerate]
    what: "a geometry type that GeoJSON does not have"
  - file: geometry/geojson_feature_without_properties.geojson
    run: validate
    exit: 2
    words: ["feature #1 has no \"properties\" object"]
    covers: [geojson-feature-incomplete]
    what: "the second feature has a geometry but no properties"
  - file: geometry/geojson_feature_null_properties.geojson
    run: validate
    exit: 2
    words: ["feature #0 has no \"properties\" object"]
    covers: [geojson-feature-incomplete]
    what: "properties: null"
  - file: geometry/geojson_feature_without_geometry.geojson
    run: validate
    exit: 1
    words: ["node G1", "the feature has no geometry"]
    covers: [geojson-feature-incomplete, geometry-empty]
    what: "a goal feature without a geometry member"
  - file: geometry/geojson_feature_null_geometry.geojson
    run: validate
    exit: 1
    words: ["node G1", "the feature has no geometry"]
    covers: [geojson-feature-incomplete, geometry-empty]
    what: "geometry: null (an unlocated feature)"
  - file: geometry/geojson_feature_without_sa_type.geojson
    run: validate
    exit: 2
    words: ["node W9", "has no \"SA_type\""]
    covers: [geojson-feature-incomplete]
    what: "a feature without SA_type"
  - file: geometry/geojson_features_object.geojson
    run: validate
    exit: 2
    words: ["has no \"features\" list"]
    covers: [geojson-feature-incomplete]
    what: "\"features\" is an object, not a list"
  - file: geometry/geojson_single_feature.geojson
    run: validate
    exit: 2
    words: ["GeoJSON must be a FeatureCollection"]
    covers: [geojson-feature-incomplete]
    what: "a single Feature instead of a FeatureCollection"
  - file: geometry/geojson_duplicate_ids.geojson
    run: validate
    exit: 2
    words: ["feature #1 (L1)", "used by two features"]
    covers: [careless]
    what: "two features with the same id"
  - file: geometry/geojson_id_with_space.geojson
    run: validate
    exit: 2
    words: ["feature #0 (Lane 1)", "contains spaces"]
    covers: [careless]
    what: "an id with a space"
  - file: geometry/geojson_displaceable_text.geojson
    run: validate
    exit: 2
    words: ["node W1", "\"displaceable\" must be true or false"]
    covers: [careless]
    what: "displaceable: \"no\""
  - file: geometry/geojson_lane_direction_nan.geojson
    run: validate
    exit: 1
    words: ["node L1", "direction: NaN or infinite component"]
    covers: [geometry-nan]
    what: "a lane direction with NaN"
  - file: geometry/geojson_lane_direction_zero.geojson
    run: validate
    exit: 1
    words: ["node L1", "direction: the zero vector has no direction"]
    covers: [geometry-degenerate]
    what: "a lane direction [0, 0]"
  - file: geometry/geojson_keyword_property.geojson
    run: validate
    exit: 2
    words: ["node W1", "property key '@context' is a JSON-LD keyword"]
    covers: [context-remote]
    what: "a JSON-LD keyword as a GeoJSON property"
  - file: geometry/geojson_nested_remote_context.geojson
    run: validate
    exit: 2
    words: ["'https://example.org/c' is remote"]
    covers: [context-remote]
    what: "a remote @context inside a property value"
  - file: geometry/geojson_bom_crlf.geojson
    run: validate
    exit: 1
    words: ["line 5", "node P2", "self-intersecting"]
    covers: [bom, crlf]
    what: "a map with BOM and CRLF; the bad pillar P2 is on line 5"
  - file: geometry/geojson_deep_coordinates.geojson
    run: validate
    exit: 2
    words: ["JSON nesting is too deep"]
    covers: [geometry-degenerate, deep-nesting]
    what: "coordinates nested 100,000 deep"
    generate: geojson_deep_coordinates
  - file: geometry/geojson_property_key_with_space.geojson
    run: validate
    exit: 2
    words: ["node W1", "'kg:max speed' is not a valid IRI"]
    covers: [careless]
    what: "a property name with a space"
  - file: behaviors/filtered_cycle_self.ttl
    run: validate
    exit: 1
    words: ["node fsa_self", "cyclic (fsa_self -> fsa_self)"]
    covers: [cyclic-filtered-sa]
    what: "a filtered SA whose first argument is itself"
  - file: behaviors/filtered_cycle_three.jsonld
    run: validate
    exit: 1
    words: ["cyclic (f_goal -> f_lane -> f_wall -> f_goal)"]
    covers: [cyclic-filtered-sa]
    what: "three filtered SAs in a cycle, in JSON-LD"
  - file: behaviors/filtered_cycle_second_argument.ttl
    run: validate
    exit: 1
    words: ["node fsa_1", "cyclic (fsa_1 -> fsa_2 -> fsa_1)"]
    covers: [cyclic-filtered-sa]
    what: "a cycle through second_argument"
  - file: behaviors/eb_stop_with_value.ttl
    run: validate
    exit: 1
    words: ["node SB_x", "EB_parameter_value has 1 value(s) but kg:EB_stop (stop) expects no values"]
    covers: [parameter-count]
    what: "EB_stop takes no parameter but gets one"
  - file: behaviors/eb_avoid_four_values.jsonld
    run: validate
    exit: 1
    words: ["node SB_x", "4 value(s) but kg:EB_avoid (avoid) expects 2 value(s)"]
    covers: [parameter-count]
    what: "EB_avoid with four values instead of two"
  - file: behaviors/eb_drive_missing_values.ttl
    run: validate
    exit: 1
    words: ["node SB_x", "EB_parameter_value is missing", "expects 3 value(s)"]
    covers: [parameter-count]
    what: "EB_drive without EB_parameter_value"
  - file: behaviors/eb_values_not_a_list.ttl
    run: validate
    exit: 1
    words: ["node SB_x", "EB_parameter_value is not a list"]
    covers: [parameter-count]
    what: "a single number where a list is expected"
  - file: behaviors/eb_values_20000.ttl
    run: validate
    exit: 1
    words: ["node SB_x", "more than 10000 items"]
    covers: [parameter-count, long-list]
    what: "EB_parameter_value with 20,000 items (40,000 statements: under the statement limit)"
    generate: eb_values_20000
  - file: behaviors/tsq_direction_two_values.ttl
    run: validate
    exit: 1
    words: ["node AE_x", "2 value(s) but kg:SQ_AreaInDirection expects 3 value(s)"]
    covers: [parameter-count]
    what: "SQ_AreaInDirection with two of its three values"
  - file: behaviors/tsq_buffer_two_values.jsonld
    run: validate
    exit: 1
    words: ["node AE_x", "2 value(s) but kg:SQ_BufferArea expects 1 value(s) (buffer value)"]
    covers: [parameter-count]
    what: "SQ_BufferArea with two values"
  - file: behaviors/unit_metres_for_speed.jsonld
    run: validate
    exit: 1
    words: ["node SB_x", "position 1 (translational speed limit)", "unit 'm' in '2 m' is a length unit"]
    covers: [parameter-unit]
    what: "a length where a speed is expected"
  - file: behaviors/unit_degrees_for_angular_speed.ttl
    run: validate
    exit: 1
    words: ["node SB_x", "position 2 (rotational speed limit)", "'deg' in '30 deg' is an angle unit"]
    covers: [parameter-unit]
    what: "an angle where an angular speed is expected"
  - file: behaviors/unit_speed_for_width.ttl
    run: validate
    exit: 1
    words: ["node AE_x", "position 1 (width)", "'m/s' in '1 m/s' is a speed unit"]
    covers: [parameter-unit]
    what: "a speed where SQ_AroundArea's width (a length) is expected"
  - file: behaviors/unit_typo_kmh.jsonld
    run: validate
    exit: 1
    words: ["node SB_x", "unknown unit 'kmh'", "m/s, km/h, cm/s, mm/s"]
    covers: [parameter-unit]
    what: "km/h written kmh"
  - file: behaviors/unit_words.ttl
    run: validate
    exit: 1
    words: ["node SB_x", "'slow' is not a speed"]
    covers: [parameter-unit]
    what: "words instead of a number"
  - file: behaviors/value_nan.ttl
    run: validate
    exit: 1
    words: ["node SB_x", "nan is not a finite number"]
    covers: [parameter-unit, geometry-nan]
    what: "a NaN speed limit"
  - file: behaviors/value_infinity.jsonld
    run: validate
    exit: 1
    words: ["node SB_x", "inf is not a finite number"]
    covers: [parameter-unit, geometry-infinite]
    what: "a JSON Infinity speed limit"
  - file: behaviors/value_overflow_with_unit.ttl
    run: validate
    exit: 1
    words: ["node SB_x", "'1e999 m/s' is not a finite number"]
    covers: [parameter-unit, geometry-infinite]
    what: "1e999 m/s (overflows to infinity)"
  - file: behaviors/value_huge_integer.ttl
    run: validate
    exit: 1
    words: ["node SB_x", "(401 characters) is not a finite number"]
    covers: [parameter-unit, geometry-infinite]
    what: "a speed of 10^400 m/s as an integer (crashed with OverflowError)"
  - file: behaviors/direction_huge_integer.jsonld
    run: validate
    exit: 1
    words: ["node SB_x", "direction array", "NaN or infinite component"]
    covers: [parameter-unit, geometry-infinite]
    what: "a direction [10^400, 0] (crashed with OverflowError)"
  - file: behaviors/direction_three_items.ttl
    run: validate
    exit: 1
    words: ["node SB_x", "position 3 (direction array): 3 item(s) instead of two numbers"]
    covers: [parameter-count]
    what: "a direction with three components"
  - file: behaviors/unknown_eb_typo.ttl
    run: validate
    exit: 1
    words: ["node SB_x", "unknown elementary behavior", "did you mean EB_stop"]
    covers: [unknown-eb]
    what: "EB_stpo for EB_stop"
  - file: behaviors/unknown_eb_iri.jsonld
    run: validate
    exit: 1
    words: ["node SB_x", "unknown elementary behavior", "https://example.org/robot#Drive"]
    covers: [unknown-eb]
    what: "an EB from another vocabulary"
  - file: behaviors/unknown_eb_number.jsonld
    run: validate
    exit: 1
    words: ["node SB_x", "unknown elementary behavior (found: 3)"]
    covers: [unknown-eb]
    what: "a number as EB"
  - file: behaviors/unknown_eb_two.jsonld
    run: validate
    exit: 1
    words: ["node SB_x", "more than one execute_EB"]
    covers: [unknown-eb]
    what: "two EBs in a list"
  - file: behaviors/unknown_intention_typo.ttl
    run: validate
    exit: 1
    words: ["node SB_x", "unknown intention", "did you mean Safety"]
    covers: [unknown-intention]
    what: "kg:Saftey for kg:Safety"
  - file: behaviors/unknown_intention_boolean.jsonld
    run: validate
    exit: 1
    words: ["node SB_x", "unknown intention (found: true)"]
    covers: [unknown-intention]
    what: "true as intention"
  - file: behaviors/unknown_intention_in_priority.ttl
    run: validate
    exit: 1
    words: ["node my_priority", "kg:Comfort"]
    covers: [unknown-intention]
    what: "a priority list naming an intention that does not exist"
  - file: behaviors/unknown_fsq.ttl
    run: validate
    exit: 1
    words: ["node fsa", "unknown filtering spatial query", "Overlap"]
    covers: [unknown-eb]
    what: "kg:Overlap is not a filtering spatial query"
  - file: behaviors/unknown_key_typo.ttl
    run: validate
    exit: 1
    words: ["node SB_x", "unknown key 'intention_typ'", "did you mean intention_type"]
    covers: [careless]
    what: "intention_typ for intention_type"
  - file: behaviors/unknown_sa_type.jsonld
    run: validate
    exit: 1
    words: ["node SA_wall", "Walls"]
    covers: [careless]
    what: "SA_type Walls"
  - file: behaviors/target_not_in_map.ttl
    run: validate
    exit: 1
    words: ["node AE_x", "G9"]
    covers: [careless]
    what: "a behavior on map SA G9, validated together with a map that has no G9"
    with: [scenarios/support/lab.geojson]
  - file: behaviors/tsq_huge_buffer.ttl
    run: validate
    exit: 1
    words: ["node AE_x", "position 1 (buffer value): 1e+308 m is beyond the map bound of 1e+12 m"]
    covers: [parameter-unit, geometry-infinite]
    what: "a buffer of 1e308 m (the behavior map crashed in GEOS on it)"
  - file: scenarios/unknown_key_goal.yaml
    run: scenario
    exit: 1
    words: ["line 7, column 1", "node goal", "unknown key 'goal'; did you mean 'goals'?"]
    covers: [scenario-unknown-key]
    what: "goal: instead of goals:"
  - file: scenarios/unknown_key_nested.yaml
    run: scenario
    exit: 1
    words: ["node robot.max_speed", "unknown key 'max_speed'"]
    covers: [scenario-unknown-key]
    what: "robot.max_speed is not a key"
  - file: scenarios/unknown_key_event.yaml
    run: scenario
    exit: 1
    words: ["node events[0].add_behaviour_area", "unknown key"]
    covers: [scenario-unknown-key]
    what: "an event key misspelled"
  - file: scenarios/unknown_key_case.yaml
    run: scenario
    exit: 1
    words: ["node Name", "unknown key 'Name'"]
    covers: [scenario-unknown-key]
    what: "Name: with a capital letter"
  - file: scenarios/wrong_type_duration_unit.yaml
    run: scenario
    exit: 1
    words: ["line 8, column 11", "node duration", "expected a number, got '30 s' (text)"]
    covers: [scenario-wrong-type]
    what: "a duration with a unit"
  - file: scenarios/wrong_type_goals_string.yaml
    run: scenario
    exit: 1
    words: ["node goals", "expected a list"]
    covers: [scenario-wrong-type]
    what: "goals as one string"
  - file: scenarios/wrong_type_limits.yaml
    run: scenario
    exit: 1
    words: ["node robot.limits[1]", "expected a number, got 'fast'"]
    covers: [scenario-wrong-type]
    what: "limits as text"
  - file: scenarios/wrong_type_exponent.yaml
    run: scenario
    exit: 1
    words: ["node dt", "'1e-2'", "1.0e+3"]
    covers: [scenario-wrong-type]
    what: "1e-2 is text in YAML 1.1"
  - file: scenarios/wrong_type_start_two.yaml
    run: scenario
    exit: 1
    words: ["node robot.start", "exactly 3 items, got 2"]
    covers: [scenario-wrong-type]
    what: "a start pose without theta"
  - file: scenarios/wrong_type_boolean_key.yaml
    run: scenario
    exit: 1
    words: ["node on", "is not text"]
    covers: [scenario-wrong-type]
    what: "on: is a boolean key in YAML"
  - file: scenarios/wrong_type_date.yaml
    run: scenario
    exit: 1
    words: ["node duration", "got date"]
    covers: [scenario-wrong-type]
    what: "a date where a number is expected"
  - file: scenarios/missing_key_dt.yaml
    run: scenario
    exit: 1
    words: ["node (top level)", "missing key 'dt'"]
    covers: [scenario-wrong-type]
    what: "no dt"
  - file: scenarios/missing_map_file.yaml
    run: scenario
    exit: 2
    words: ["node map", "file not found", "lab_v2.geojson"]
    covers: [scenario-missing-file]
    what: "the map file does not exist"
  - file: scenarios/missing_behaviors_file.yaml
    run: scenario
    exit: 2
    words: ["node behaviors[1]", "file not found", "extra.ttl"]
    covers: [scenario-missing-file]
    what: "the second behaviors file does not exist"
  - file: scenarios/map_wrong_extension.yaml
    run: scenario
    exit: 1
    words: ["node map", "extension '.yaml'"]
    covers: [scenario-missing-file]
    what: "a map with the .yaml extension"
  - file: scenarios/map_url.yaml
    run: scenario
    exit: 2
    words: ["node map", "is a URL"]
    covers: [scenario-missing-file]
    what: "a URL as map"
  - file: scenarios/map_absolute.yaml
    run: scenario
    exit: 2
    words: ["node map", "is an absolute path"]
    covers: [scenario-missing-file]
    what: "an absolute path as map"
  - file: scenarios/map_outside_folder.yaml
    run: scenario
    exit: 2
    words: ["node map", "outside"]
    covers: [scenario-missing-file]
    what: "a path escaping the corpus folder"
  - file: scenarios/map_nul_character.yaml
    run: scenario
    exit: 1
    words: ["node map", "contains a NUL character"]
    covers: [scenario-missing-file]
    what: "a NUL character in the map path"
  - file: scenarios/map_name_too_long.yaml
    run: scenario
    exit: 2
    words: ["node map", "cannot access"]
    covers: [scenario-missing-file]
    what: "a file name longer than the file system allows"
  - file: scenarios/nan_radius.yaml
    run: scenario
    exit: 1
    words: ["node robot.radius", "nan is not a finite number"]
    covers: [geometry-nan]
    what: "a NaN radius"
  - file: scenarios/infinite_start.yaml
    run: scenario
    exit: 1
    words: ["node robot.start[0]", "inf is not a finite number"]
    covers: [geometry-infinite]
    what: "an infinite start position"
  - file: scenarios/huge_start.yaml
    run: scenario
    exit: 1
    words: ["node robot.start[1]", "too far from the map origin"]
    covers: [geometry-infinite]
    what: "a start position of 1e300 m"
  - file: scenarios/huge_integer.yaml
    run: scenario
    exit: 1
    words: ["line 8, column 11", "node duration", "a number of 500 characters"]
    covers: [scenario-wrong-type]
    what: "an integer of 500 digits (crashed: Python cannot convert it)"
  - file: scenarios/yaml_syntax_error.yaml
    run: scenario
    exit: 2
    words: ["YAML syntax error", "line"]
    covers: [scenario-wrong-type]
    what: "an unclosed bracket"
  - file: scenarios/yaml_tab_indent.yaml
    run: scenario
    exit: 2
    words: ["line 7, column 1", "YAML syntax error", "'\\t'"]
    covers: [scenario-wrong-type]
    what: "a tab used for indentation"
  - file: scenarios/yaml_alias_bomb.yaml
    run: scenario
    exit: 2
    words: ["YAML aliases", "not accepted"]
    covers: [rdfxml-entities]
    what: "the YAML billion laughs"
  - file: scenarios/yaml_python_tag.yaml
    run: scenario
    exit: 2
    words: ["YAML tag not accepted", "python/object/apply:os.system"]
    covers: [scenario-wrong-type]
    what: "a Python object tag"
  - file: scenarios/yaml_duplicate_key.yaml
    run: scenario
    exit: 1
    words: ["node duration", "appears twice"]
    covers: [scenario-unknown-key]
    what: "duration given twice"
  - file: scenarios/yaml_control_character.yaml
    run: scenario
    exit: 2
    words: ["line 2, column", "#x0007 is not allowed"]
    covers: [binary-garbage]
    what: "a BEL control character in the name (crashed: ReaderError)"
  - file: scenarios/yaml_deep_nesting.yaml
    run: scenario
    exit: 2
    words: ["YAML nesting is too deep"]
    covers: [deep-nesting]
    what: "a description nested 100,000 brackets deep (crashed: RecursionError)"
    generate: yaml_deep_nesting
  - file: scenarios/empty.yaml
    run: scenario
    exit: 1
    words: ["the scenario file is empty"]
    covers: [empty-file]
    what: "an empty file"
  - file: scenarios/comments_only.yaml
    run: scenario
    exit: 1
    words: ["the scenario file is empty"]
    covers: [empty-file]
    what: "only comments"
  - file: scenarios/binary_garbage.yaml
    run: scenario
    exit: 2
    words: ["not UTF-8 text"]
    covers: [binary-garbage]
    what: "binary data"
  - file: scenarios/bom_crlf.yaml
    run: scenario
    exit: 1
    words: ["line 6, column 1", "node robto", "did you mean 'robot'"]
    covers: [bom, crlf]
    what: "BOM and CRLF; the unknown key is on line 6"
  - file: scenarios/not_a_mapping.yaml
    run: scenario
    exit: 1
    words: ["node (top level)", "must be a mapping"]
    covers: [scenario-wrong-type]
    what: "a list of keys"
  - file: scenarios/multiple_documents.yaml
    run: scenario
    exit: 2
    words: ["expected a single document"]
    covers: [scenario-wrong-type]
    what: "two YAML documents"
  - file: scenarios/oversize.yaml
    run: scenario
    exit: 2
    words: ["more than the limit of 1048576"]
    covers: [huge-file]
    what: "a scenario of 1 MiB + 1 byte (sparse, made at test time)"
    generate: oversize_scenario
  - file: scenarios/laser_seed_negative.yaml
    run: scenario
    exit: 1
    words: ["node laser.seed", "must be >= 0"]
    covers: [scenario-wrong-type]
    what: "a negative laser seed (build_laser crashed: numpy refuses it)"
  - file: scenarios/event_two_actions.yaml
    run: scenario
    exit: 1
    words: ["node events[0]", "exactly one action"]
    covers: [scenario-wrong-type]
    what: "an event with two actions"
  - file: scenarios/ba_bowtie.yaml
    run: scenario
    exit: 1
    words: ["node events[0].add_behavior_area.coordinates_x", "not simple"]
    covers: [geometry-self-intersecting]
    what: "an injected BA drawn as a bow tie"
  - file: scenarios/ba_collinear.yaml
    run: scenario
    exit: 1
    words: ["node events[0].add_behavior_area.coordinates_x", "no area"]
    covers: [geometry-degenerate]
    what: "an injected BA with collinear vertices"
  - file: scenarios/ba_nan_vertex.yaml
    run: scenario
    exit: 1
    words: ["node events[0].add_behavior_area.coordinates_y[2]", "nan is not a finite number"]
    covers: [geometry-nan]
    what: "an injected BA with a NaN vertex"
  - file: scenarios/ba_huge_vertex.yaml
    run: scenario
    exit: 1
    words: ["node events[0].add_behavior_area.coordinates_x[1]", "too far from the map origin"]
    covers: [geometry-infinite]
    what: "an injected BA with a vertex at 1e300 m"
  - file: scenarios/ba_wrong_unit.yaml
    run: scenario
    exit: 1
    words: ["node events[0].add_behavior_area.EB_parameter_value[0]", "unit 'm' in '2 m' is a length unit"]
    covers: [parameter-unit]
    what: "a speed limit in metres"
  - file: scenarios/ba_unknown_unit.yaml
    run: scenario
    exit: 1
    words: ["node events[0].add_behavior_area.EB_parameter_value[0]", "unknown unit 'mph'"]
    covers: [parameter-unit]
    what: "a speed limit in mph"
  - file: scenarios/ba_parameter_count.yaml
    run: scenario
    exit: 1
    words: ["node events[0].add_behavior_area.EB_parameter_value", "1 value(s) for 2 parameter type(s)"]
    covers: [parameter-count]
    what: "one value for two parameter types"
  - file: scenarios/ba_parameter_for_stop.yaml
    run: scenario
    exit: 1
    words: ["node events[0].add_behavior_area.EB_parameter_type[0]", "EB stop has no parameter 'translational speed limit'"]
    covers: [parameter-count]
    what: "a parameter type that EB stop does not take"
  - file: scenarios/ba_unknown_eb.yaml
    run: scenario
    exit: 1
    words: ["node events[0].add_behavior_area.EB_type", "'hover'", "is unknown"]
    covers: [unknown-eb]
    what: "an unknown EB type"
  - file: scenarios/ba_unknown_intention.yaml
    run: scenario
    exit: 1
    words: ["node events[0].add_behavior_area.intention_type", "did you mean 'Safety'"]
    covers: [unknown-intention]
    what: "a misspelled intention"
  - file: scenarios/priority_unknown_intention.yaml
    run: scenario
    exit: 1
    words: ["node priority[3]", "'Speed'"]
    covers: [unknown-intention]
    what: "an unknown intention in the priority"
  - file: scenarios/obstacle_degenerate.yaml
    run: scenario
    exit: 1
    words: ["node obstacles[0].polygon", "no area"]
    covers: [geometry-degenerate]
    what: "an obstacle whose vertices coincide"
  - file: scenarios/human_path_empty.yaml
    run: scenario
    exit: 1
    words: ["node humans[0].path", "expected at least 1 item, got 0"]
    covers: [geometry-empty]
    what: "a human without a path"
  - file: scenarios/obstacle_nan_first_vertex.yaml
    run: scenario
    exit: 1
    words: ["node obstacles[0].polygon[0][0]", "nan is not a finite number"]
    covers: [geometry-nan]
    what: "an obstacle whose first vertex is NaN (crashed: GEOSException closing the ring)"
  - file: scenarios/ba_nan_first_vertex.yaml
    run: scenario
    exit: 1
    words: ["node events[0].add_behavior_area.coordinates_x[0]", "nan is not a finite number"]
    covers: [geometry-nan]
    what: "an injected BA whose first vertex is NaN (crashed: GEOSException closing the ring)"

  # ---- issue 13 (hardening v2) --------------------------------------------------------------------
  # JSON-LD constructs after which rdflib's parser silently drops statements: merged or refused
  - file: rdf/jsonld_named_graph_unknown_eb.jsonld
    run: validate
    exit: 1
    words: ["node SB_ng", "unknown elementary behavior (found: kg:EB_teleport", "unknown intention (found: kg:Hurry"]
    covers: [jsonld-dropped-statements, unknown-eb]
    what: "an SB inside a nested named graph ({\"@id\": ..., \"@graph\": [...]}): was dropped (validate said OK), now merged and checked"
  - file: rdf/jsonld_top_level_named_graph.jsonld
    run: validate
    exit: 1
    words: ["node SB_tn", "unknown elementary behavior (found: kg:EB_nope"]
    covers: [jsonld-dropped-statements, unknown-eb]
    what: "the whole document as a named graph (top-level @id next to @graph): every statement was dropped"
  - file: rdf/jsonld_graph_container_unknown_eb.jsonld
    run: validate
    exit: 1
    words: ["node SB_gc", "unknown elementary behavior (found: kg:EB_nope"]
    covers: [jsonld-dropped-statements, unknown-eb]
    what: "SBs in a named graph made by a term with @container [@graph, @id]: merged and checked"
  - file: rdf/jsonld_included_unknown_eb.jsonld
    run: validate
    exit: 1
    words: ["node SB_inc", "unknown elementary behavior (found: kg:EB_nope"]
    covers: [jsonld-dropped-statements, unknown-eb]
    what: "an SB inside @included: read and checked like any other node"
  - file: rdf/jsonld_term_mapped_to_null.jsonld
    run: validate
    exit: 2
    words: ["maps the term 'execute_EB' to null", "silently drop"]
    covers: [jsonld-dropped-statements]
    what: "an inline context maps execute_EB to null: every EB of the file would vanish"
  - file: rdf/jsonld_term_id_null.jsonld
    run: validate
    exit: 2
    words: ["maps the term 'intention_type' to null"]
    covers: [jsonld-dropped-statements]
    what: "an inline context gives intention_type {\"@id\": null}"
  - file: rdf/jsonld_vocab_null.jsonld
    run: validate
    exit: 2
    words: ["\"@vocab\": null in an inline @context"]
    covers: [jsonld-dropped-statements]
    what: "@vocab reset to null: keys would expand to nothing and be dropped"
  - file: rdf/jsonld_base_null.jsonld
    run: validate
    exit: 2
    words: ["\"@base\" in an inline @context is refused"]
    covers: [jsonld-dropped-statements]
    what: "@base null: relative ids no longer resolve, every node would be dropped"
  - file: rdf/jsonld_context_null_in_node.jsonld
    run: validate
    exit: 2
    words: ["node SB_cn", "\"@context\": null resets the context"]
    covers: [jsonld-dropped-statements]
    what: "a node resets the context with null: its keys would mean nothing (the SB vanished)"
  - file: rdf/jsonld_unknown_keyword.jsonld
    run: validate
    exit: 2
    words: ["node SB_uk", "'@comment' has the form of a JSON-LD keyword but is none"]
    covers: [jsonld-dropped-statements]
    what: "a key of keyword form (@comment): JSON-LD ignores it"
  - file: rdf/jsonld_null_value.jsonld
    run: validate
    exit: 2
    words: ["node SA_wall", "key 'displaceable' is null"]
    covers: [jsonld-dropped-statements]
    what: "\"displaceable\": null was dropped silently (the class default took over)"
  - file: rdf/jsonld_null_in_list.jsonld
    run: validate
    exit: 2
    words: ["node SB_nl", "an array holds null"]
    covers: [jsonld-dropped-statements, parameter-count]
    what: "null as a parameter value: the list lost an item"
  - file: rdf/jsonld_language_on_number.jsonld
    run: validate
    exit: 2
    words: ["node SB_ln", "@language \"en\" is given for the non-text value 0.4"]
    covers: [jsonld-dropped-statements]
    what: "a value object with @language on a number (invalid JSON-LD; rdflib dropped the tag)"
  - file: rdf/jsonld_value_object_extra_key.jsonld
    run: validate
    exit: 2
    words: ["node SB_vx", "also has the key 'unit'"]
    covers: [jsonld-dropped-statements]
    what: "a value object with an extra key (\"unit\": \"m/s\"): the key was dropped, the number read as SI"
  - file: rdf/jsonld_nest_not_object.jsonld
    run: validate
    exit: 2
    words: ["node SB_ns", "'properties' holds str \"NoDamage\" instead of an object"]
    covers: [jsonld-dropped-statements]
    what: "\"properties\" (an @nest key) given a string: silently ignored"
  - file: rdf/jsonld_blank_node_key.jsonld
    run: validate
    exit: 2
    words: ["node SB_bk", "'_:priority' is a blank-node name"]
    covers: [jsonld-dropped-statements]
    what: "a blank-node name as key: JSON-LD drops the statement"
  - file: rdf/jsonld_reverse_text.jsonld
    run: validate
    exit: 2
    words: ["node SA_wall", "'AE_rt' is used as the subject of kg:execute_transformation_on"]
    covers: [jsonld-dropped-statements]
    what: "a reverse term given a text value: a literal as subject (nothing kgcop can query)"
  - file: geometry/geojson_property_null.geojson
    run: validate
    exit: 2
    words: ["node L1", "property 'direction' is null"]
    covers: [jsonld-dropped-statements]
    what: "a GeoJSON property set to null (a lane direction): was dropped without a word"
  # physical SAs (walls, pillars and subclasses) without area; SAs an SB's EqualArea would turn into nothing
  - file: geometry/geojson_wall_linestring.geojson
    run: validate
    exit: 1
    words: ["node W_cross", "kg:Wall (a physical body) drawn as a LineString, which has no area", "buffer"]
    covers: [geometry-no-area, geometry-degenerate]
    what: "a wall drawn as a line across the lane: validated OK, gave no no-enter area, and the robot drove through it"
  - file: geometry/geojson_pillar_point.geojson
    run: validate
    exit: 1
    words: ["node P2", "kg:Pillar (a physical body) drawn as a Point"]
    covers: [geometry-no-area, geometry-degenerate]
    what: "a pillar drawn as a point"
  - file: geometry/geojson_wall_multipoint.geojson
    run: validate
    exit: 1
    words: ["node W_posts", "drawn as a MultiPoint"]
    covers: [geometry-no-area, geometry-degenerate]
    what: "a wall drawn as a row of points"
  - file: geometry/wkt_subclass_wall_line.ttl
    run: validate
    exit: 1
    words: ["node W_glass", "is a GlassWall (a physical body) drawn as a LineString"]
    covers: [geometry-no-area, geometry-degenerate]
    what: "a user's subclass of kg:Wall drawn as a line"
  - file: geometry/wkt_wall_sliver.ttl
    run: validate
    exit: 1
    words: ["node W_thin", "drawn as a Polygon of 1e-12 m²"]
    covers: [geometry-no-area, geometry-degenerate]
    what: "a wall polygon of 1e-12 m²: too small for any behavior area"
  - file: behaviors/equal_area_on_lane_line.ttl
    run: validate
    exit: 1
    words: ["node SB_drive", "executes kg:SQ_EqualArea on L9, drawn as a LineString", "no behavior area"]
    covers: [geometry-no-area]
    what: "a lane drawn as its centre line, driven on with SQ_EqualArea: no drive area (was a run-time warning)"
  - file: behaviors/equal_area_on_point_goal.ttl
    run: validate
    exit: 1
    words: ["node SB_stop", "executes kg:SQ_EqualArea on G7, drawn as a Point"]
    covers: [geometry-no-area]
    what: "a goal drawn as a point: the stop-at-destination SB would never stop the robot"
  # filtered-SA expressions that are not small trees
  - file: behaviors/filter_diamond_40.ttl
    run: validate
    exit: 1
    words: ["node SB_x", "expands to more than 256 filtered SAs (40 levels)", "f1 is named more than once"]
    covers: [filter-not-tree]
    what: "a 40-level diamond (each level names the next as both arguments): 4 KB, 2^40 nodes when expanded (behavior-map grew past 1.4 GiB)"
  - file: behaviors/filter_diamond_9.ttl
    run: validate
    exit: 1
    words: ["node SB_x", "expands to more than 256 filtered SAs (9 levels)"]
    covers: [filter-not-tree]
    what: "a 9-level diamond: 1023 nodes once expanded"
  - file: behaviors/filter_chain_33.ttl
    run: validate
    exit: 1
    words: ["node SB_x", "is 33 levels deep; kgcop allows 32"]
    covers: [filter-not-tree]
    what: "a filter chain one level beyond the bound"
  - file: behaviors/filter_chain_1200.ttl
    run: validate
    exit: 1
    words: ["node SB_x", "is 1200 levels deep"]
    covers: [filter-not-tree]
    what: "a chain of 1200 filters (110 KB): behavior-map ended in a RecursionError traceback inside rdflib"
    generate: filter_chain_1200
  # inference blow-up: bounded, refused with the construct named
  - file: rdf/inference_subclass_chain_250.ttl
    run: validate
    exit: 2
    words: ["node C250", "rdfs:subClassOf chain from C250 is 253 levels deep; kgcop accepts 32"]
    covers: [inference-blowup]
    what: "250 classes in one subClassOf chain (7 KB): validate took 36 s (500: over 2 min)"
  - file: rdf/inference_subproperty_chain_40.ttl
    run: validate
    exit: 2
    words: ["node p40", "rdfs:subPropertyOf chain from p40 is 42 levels deep"]
    covers: [inference-blowup]
    what: "a subPropertyOf chain of 40 properties"
  - file: rdf/inference_sameas_chain_100.ttl
    run: validate
    exit: 2
    words: ["node n0", "more than 300000 rule applications", "owl:sameAs"]
    covers: [inference-blowup]
    what: "an owl:sameAs chain of 100 links: validate took 35 s"
  - file: rdf/inference_transitive_chain_200.ttl
    run: validate
    exit: 2
    words: ["node next_to", "more than 300000 rule applications", "owl:TransitiveProperty"]
    covers: [inference-blowup]
    what: "an owl:TransitiveProperty chain of 200 links: validate took 18 s"
  - file: rdf/inference_wide_hierarchy.ttl
    run: validate
    exit: 2
    words: ["more than 5000 schema statements"]
    covers: [inference-blowup, huge-file]
    what: "6,000 classes directly under kg:Wall (60,000: owlrl's TBox closure ran for minutes)"
    generate: inference_wide_hierarchy
  - file: rdf/inference_derived_blowup.ttl
    run: validate
    exit: 2
    words: ["would derive more than 300000 statements"]
    covers: [inference-blowup, huge-file]
    what: "6,000 walls of a class with 60 superclasses: 360,000 derived types"
    generate: inference_derived_blowup
  # scenario size: bounded lists, ticks and dt
  - file: scenarios/behaviors_3000_times.yaml
    run: scenario
    exit: 1
    words: ["node behaviors", "expected at most 64 items, got 3000"]
    covers: [scenario-size]
    what: "one behaviors file named 3,000 times (69 KB): parsed 3,000 times, > 60 s and 1.2 GiB"
    generate: behaviors_3000_times
  - file: scenarios/behaviors_too_many_files.yaml
    run: scenario
    exit: 1
    words: ["node behaviors", "expected at most 64 items, got 65"]
    covers: [scenario-size]
    what: "65 behaviors files"
  - file: scenarios/humans_1000.yaml
    run: scenario
    exit: 1
    words: ["node humans", "expected at most 50 items, got 1000"]
    covers: [scenario-size]
    what: "1,000 scripted humans: 124 ms per tick and no deadline fallback (10,000: > 60 s for 50 ticks)"
    generate: humans_1000
  - file: scenarios/obstacle_5000_vertices.yaml
    run: scenario
    exit: 1
    words: ["node obstacles[0].polygon", "expected at most 1000 items, got 5000"]
    covers: [scenario-size]
    what: "an unknown obstacle with 5,000 vertices"
    generate: obstacle_5000_vertices
  - file: scenarios/events_2000.yaml
    run: scenario
    exit: 1
    words: ["node events", "expected at most 1000 items, got 2000"]
    covers: [scenario-size]
    what: "2,000 scheduled events"
    generate: events_2000
  - file: scenarios/dt_denormal.yaml
    run: scenario
    exit: 1
    words: ["node dt", "1e-300 is out of range: must be >= 0.01"]
    covers: [scenario-size, scenario-wrong-type]
    what: "dt of 1e-300 s"
  - file: scenarios/ticks_too_many.yaml
    run: scenario
    exit: 1
    words: ["node duration", "is 8640000 ticks, more than the 100000 kgcop simulates"]
    covers: [scenario-size]
    what: "a day at dt 0.01 s: 8.6 million ticks (a million used to be accepted)"
  # scenario file roots: the scenario's own folder (and kgcop's bundled data), not its parent
  - file: scenarios/map_in_parent_folder.yaml
    run: scenario
    exit: 2
    words: ["node map", "'../geometry/geojson_single_feature.geojson' resolves to", "outside the scenario's folder"]
    covers: [scenario-root, scenario-missing-file]
    what: "a map in the folder next to the scenario's: was read (paths were resolved against the parent folder)"
  - file: scenarios/behaviors_in_parent_folder.yaml
    run: scenario
    exit: 2
    words: ["node behaviors[1]", "outside the scenario's folder"]
    covers: [scenario-root, scenario-missing-file]
    what: "a behaviors file of the neighbouring folder"
  - file: scenarios/map_symlink_out_of_folder.yaml
    run: scenario
    exit: 2
    words: ["node map", "'support_link.geojson' resolves to", "outside the scenario's folder"]
    covers: [scenario-root, scenario-missing-file]
    what: "a symbolic link in the scenario's folder to a file of the folder above"
    generate: symlink_out
  # clean errors: lone surrogates
  - file: rdf/jsonld_lone_surrogate_id.jsonld
    run: validate
    exit: 2
    words: ["the text 'SB_\\ud800' contains a lone surrogate"]
    covers: [lone-surrogate, malformed-jsonld]
    what: "a lone surrogate escape in an @id: the text report crashed with UnicodeEncodeError"
  - file: rdf/turtle_lone_surrogate_iri.ttl
    run: validate
    exit: 2
    words: ["contains a lone surrogate (\\ud800)"]
    covers: [lone-surrogate, malformed-turtle]
    what: "a lone surrogate escape in a Turtle IRI"
  - file: rdf/turtle_lone_surrogate_literal.ttl
    run: validate
    exit: 2
    words: ["node SA_wall", "contains a lone surrogate (\\udfff)"]
    covers: [lone-surrogate, malformed-turtle]
    what: "a lone surrogate escape in a Turtle string"
  - file: geometry/geojson_lone_surrogate_id.geojson
    run: validate
    exit: 2
    words: ["the text 'P\\ud8001' contains a lone surrogate"]
    covers: [lone-surrogate]
    what: "a lone surrogate in a GeoJSON feature id"
  # clean errors: messages safe to print
  - file: geometry/geojson_osc_sa_type.geojson
    run: validate
    exit: 2
    words: ["node W_south", "Wall\\x1b[2J\\x1b[H\\x1b]0;owned\\x07", "control characters"]
    covers: [unprintable]
    what: "ESC and OSC sequences in an SA_type: echoed raw, they cleared the screen and retitled the terminal"
  - file: geometry/geojson_control_char_id.geojson
    run: validate
    exit: 2
    words: ["node W_north\\x1b[8m", "contains spaces, control characters"]
    covers: [unprintable]
    what: "an id ending in ESC[8m (concealed text): hid the fix line"
  - file: behaviors/unit_bidi_override.ttl
    run: validate
    exit: 1
    words: ["node SB_x", "non-ASCII character(s) '\\u202e'"]
    covers: [unprintable, parameter-unit]
    what: "a right-to-left override after a unit: the message was shown reversed"
  - file: geometry/geojson_sa_type_5mb.geojson
    run: validate
    exit: 1
    words: ["unknown class 'WWWWW", "characters]..."]
    covers: [unprintable, huge-file]
    what: "a 5 MB SA_type: the whole value was echoed (5 MB of output)"
    generate: geojson_sa_type_5mb
  - file: behaviors/turtle_intention_10mb.ttl
    run: validate
    exit: 1
    words: ["node SB_x", "AAAAA", "characters]..."]
    covers: [unprintable, huge-file]
    what: "a 10 MB intention string: echoed in full"
    generate: turtle_intention_10mb
  # clean errors: CR-only line ends
  - file: behaviors/cr_only_unknown_eb.ttl
    run: validate
    exit: 1
    words: ["line 5, node SB_x", "unknown elementary behavior (found: kg:EB_teleport"]
    covers: [cr-line-ends]
    what: "CR-only line ends: the first comment swallowed the file ('holds no statements')"
  - file: rdf/turtle_cr_only_syntax_error.ttl
    run: validate
    exit: 2
    words: ["line 6, column", "newline found in string literal"]
    covers: [cr-line-ends, malformed-turtle]
    what: "CR-only line ends and a syntax error: the line was wrong"
  - file: rdf/jsonld_cr_only_syntax_error.jsonld
    run: validate
    exit: 2
    words: ["line 4, column", "JSON syntax error"]
    covers: [cr-line-ends, malformed-jsonld]
    what: "CR-only JSON-LD with a trailing comma on line 4"
  # clean errors: ASCII numerals only
  - file: behaviors/unit_arabic_indic_digit.ttl
    run: validate
    exit: 1
    words: ["node SB_x", "has the digit '٣' (U+0663), which is not an ASCII digit"]
    covers: [unicode-digits, parameter-unit]
    what: "\"٣ m/s\" was read as 3 m/s"
  - file: behaviors/unit_fullwidth_digits.jsonld
    run: validate
    exit: 1
    words: ["node SB_x", "(U+FF14), which is not an ASCII digit"]
    covers: [unicode-digits, parameter-unit]
    what: "fullwidth \"４０ deg/s\" was read as 40 deg/s"
  - file: behaviors/unit_devanagari_buffer.ttl
    run: validate
    exit: 1
    words: ["node AE_x", "(U+0966), which is not an ASCII digit"]
    covers: [unicode-digits, parameter-unit]
    what: "a buffer width in Devanagari digits"
  - file: scenarios/ba_fullwidth_digits.yaml
    run: scenario
    exit: 1
    words: ["node events[0].add_behavior_area.EB_parameter_value[0]", "(U+FF10), which is not an ASCII digit"]
    covers: [unicode-digits]
    what: "an injected BA speed limit in fullwidth digits"
  # clean errors: values that underflow to zero
  - file: behaviors/unit_underflow.ttl
    run: validate
    exit: 1
    words: ["node SB_x", "'1e-400 rad/s' is too small to be represented: it would be read as 0"]
    covers: [underflow, parameter-unit]
    what: "\"1e-400 rad/s\" silently became a rotational limit of 0"
  - file: rdf/jsonld_number_underflow.jsonld
    run: validate
    exit: 2
    words: ["line 2, column", "the number 1e-400 is too small to be represented"]
    covers: [underflow, malformed-jsonld]
    what: "a JSON number 1e-400: read as 0"
  - file: scenarios/limits_underflow.yaml
    run: scenario
    exit: 1
    words: ["node robot.limits[0]", "the number 1.0e-400 is too small to be represented"]
    covers: [underflow]
    what: "a speed limit of 1.0e-400 in the scenario: read as 0 (and then called 'out of range')"
  # clean errors: the real problem named
  - file: rdf/priority_12000_items.ttl
    run: validate
    exit: 1
    words: ["node P", "priority_order has more than 10000 items"]
    covers: [real-problem, long-list]
    what: "a priority list of 12,000 items was called 'not a list' (the issue's 40,000 the same, in 4x the time)"
    generate: priority_12000
  - file: geometry/geojson_lane_direction_denormal.geojson
    run: validate
    exit: 1
    words: ["node L1", "[5e-324, 0] is too short to have a direction"]
    covers: [real-problem]
    what: "a lane direction [5e-324, 0]: passed validate, refused later as 'not a 2-vector'"
  - file: behaviors/direction_denormal.ttl
    run: validate
    exit: 1
    words: ["node SB_x", "[5e-324, 0] is too short to have a direction"]
    covers: [real-problem]
    what: "a drive direction of length 5e-324"
  - file: rdf/symlink_loop.ttl
    run: validate
    exit: 2
    words: ["the path is a loop of symbolic links"]
    covers: [real-problem, missing-file]
    what: "a symbolic link to itself was called 'no such file'"
    generate: symlink_loop
  - file: behaviors/turtle_double_underflow.ttl
    run: validate
    exit: 2
    words: ["line 5, column", "the number 1e-400 is too small to be represented"]
    covers: [underflow, malformed-turtle]
    what: "a plain Turtle double 1e-400 (the same text in a label on the line above is not taken for it)"
  - file: geometry/geojson_crs84_without_origin.geojson
    run: validate
    exit: 2
    words: ["node crs", "longitude and latitude in degrees", "the degrees would be used as metres", "--origin LAT,LON"]
    covers: [careless]
    what: "a map in longitude/latitude (QGIS's CRS84) without a local origin: its degrees were used as metres"
  - file: geometry/geojson_web_mercator_without_origin.geojson
    run: validate
    exit: 2
    words: ["node crs", "EPSG::3857", "scale at the map is 1.52, not 1"]
    covers: [careless]
    what: "a map in Web Mercator, whose 'metres' are 1/cos(latitude) too large, without a local origin"
  - file: geometry/geojson_crs_link.geojson
    run: validate
    exit: 2
    words: ["node crs", "links to a CRS definition elsewhere", "never fetches"]
    covers: [careless]
    what: "a crs member of type link (GeoJSON 2008), which would need a fetch"
  - file: geometry/geojson_unknown_class_typo.geojson
    run: validate
    exit: 1
    words: ["node W1", "unknown class 'Wal'; did you mean Wall?"]
    covers: [careless]
    what: "a misspelt SA_type"
  - file: geometry/geojson_feature_20001_positions.geojson
    run: validate
    exit: 2
    words: ["feature #0 (P1) has 20001 positions, more than the 20000"]
    covers: [careless]
    what: "one feature with a traced outline of 20,001 positions (the per-feature bound of a map)"
    generate: geojson_feature_20001_positions
