"""kgcop: behavior adaptation for mobile robots via semantic map compositions of constraint-based controllers.

Reference implementation of Chen et al., Front. Robot. AI 2023. Application developers write semantic
behaviors (SBs) in RDF; kgcop turns them and a semantic map into a behavior map (Algorithms 1-2), selects
the relevant behavior areas with monitors, resolves objectives and constraints by intention priority
(Algorithm 3) and solves the resulting COP as a CasADi MPC.
"""
from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as _version

try:
    __version__ = _version("kgcop")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0+unknown"

__all__ = ["__version__"]
