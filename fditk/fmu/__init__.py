"""FMUs: robot plants (and any CasADi plant) exported as FMI 3.0 model exchange, FMI 3.0
co-simulation or FMI 2.0 co-simulation units, all C linked with libm only; stepped from
Python, and co-simulated in closed loop with the residual online."""
from fditk.errors import FMUError
from fditk.fmu.catalog import FMUExport, export_all, export_plant
from fditk.fmu.cgen import KINDS
from fditk.fmu.cosim import CosimResult, cosimulate, parse_fault
from fditk.fmu.export import export_dae_fmu, export_robot_fmu, fmu_kind, robot_plant_dae
from fditk.fmu.iocosim import IOCosimResult, cosimulate_io
from fditk.fmu.stepping import CoSimPlant, FMUPlant, open_plant

__all__ = ["FMUError", "FMUPlant", "CoSimPlant", "open_plant", "robot_plant_dae",
           "export_robot_fmu", "export_dae_fmu", "fmu_kind", "KINDS", "cosimulate",
           "CosimResult", "cosimulate_io", "IOCosimResult", "parse_fault", "FMUExport",
           "export_plant", "export_all"]
