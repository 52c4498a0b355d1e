"""Namespaces of the kgcop vocabulary."""
from rdflib import Namespace
from rdflib.namespace import OWL, RDF, RDFS, SKOS, XSD

KG = Namespace("https://w3id.org/kgcop#")
GEO = Namespace("http://www.opengis.net/ont/geosparql#")
SH = Namespace("http://www.w3.org/ns/shacl#")
#: Base IRI for application entities written without a namespace (relative @id in JSON-LD, GeoJSON ids).
APP = Namespace("https://w3id.org/kgcop/app/")

__all__ = ["APP", "GEO", "KG", "OWL", "RDF", "RDFS", "SH", "SKOS", "XSD"]
