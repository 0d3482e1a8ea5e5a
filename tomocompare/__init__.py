"""tomocompare — DEM simulations of facetted particles next to X-ray holo-tomography.

The toolkit front: volume I/O, voxelize, segment, report and the command line.
The shared types and measurements live in :mod:`analysis`, the LAMMPS side in :mod:`sim`.
"""

from analysis import CalibrationError, InputError, ParticleTable, Volume, read_particles, write_particles

from .imaging import synthetic_tomogram
from .io import read_volume, write_volume, write_vti
from .segment import SegmentResult, segment
from .voxelize import voxelize
from .report import build_report
from .demo import run_demo

__version__ = "0.1.0"

__all__ = ["CalibrationError", "InputError", "ParticleTable", "Volume", "read_particles", "write_particles",
           "read_volume", "write_volume", "write_vti", "__version__",
           "voxelize", "synthetic_tomogram",
           "segment", "SegmentResult",
           "build_report", "run_demo"]
