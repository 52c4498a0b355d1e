"""Namespaces of the kgcop vocabulary."""
from rdflib import Namespace
from rdflib.namespace import OWL, RDF, RDFS, SKOS, XSD

KG = Namespace("https://w3id.org/kgcop#")
GEO = Namespace("http://www.opengis.net/ont/geosparql#")
SH = Namespace("http://www.w3.org/ns/shacl#")
#: Base IRI for application entities written without a namespace (relative @id in JSON-LD, GeoJSON ids).
APP = Namespace("https://w3id.org/kgcop/app/")
#: SA classes that are physical bodies (with their subclasses): they need an area, and the simulator makes
#: them solid (the laser sees them, the robot collides with them).
PHYSICAL_CLASSES = (KG.Wall, KG.Pillar)

__all__ = ["APP", "GEO", "KG", "OWL", "PHYSICAL_CLASSES", "RDF", "RDFS", "SH", "SKOS", "XSD"]
