"""FMUs: robot plants exported as FMI 3.0 model-exchange (CasADi, C) or FMI 2.0
co-simulation (pythonfmu) units, stepped from Python, and co-simulated in closed loop with
the residual online."""
from fditk.errors import FMUError
from fditk.fmu.catalog import FMUExport, export_all, export_plant
from fditk.fmu.cosim import CosimResult, cosimulate, parse_fault
from fditk.fmu.export import export_dae_fmu, export_robot_fmu, robot_plant_dae
from fditk.fmu.stepping import CoSimPlant, FMUPlant, open_plant

__all__ = ["FMUError", "FMUPlant", "CoSimPlant", "open_plant", "robot_plant_dae",
           "export_robot_fmu", "export_dae_fmu", "cosimulate", "CosimResult", "parse_fault",
           "FMUExport", "export_plant", "export_all"]
