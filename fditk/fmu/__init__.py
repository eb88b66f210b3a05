"""FMUs: plants exported as FMI model-exchange / co-simulation units, and co-simulation with
the residual online."""
from fditk.fmu.cosim import CosimResult, cosimulate, parse_fault
from fditk.fmu.export import (
                              CoSimPlant,
                              FMUError,
                              FMUPlant,
                              export_dae_fmu,
                              export_robot_fmu,
                              open_plant,
                              robot_plant_dae,
)

__all__ = ["FMUError", "FMUPlant", "CoSimPlant", "open_plant", "robot_plant_dae",
           "export_robot_fmu", "export_dae_fmu", "cosimulate", "CosimResult", "parse_fault"]
