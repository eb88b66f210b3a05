"""The learned observer bank of the soft-trunk paper: RBF identifier, merging, FI observers
and the decision rule."""
from fditk.bank.core import (
                             BankError,
                             IOLog,
                             IsolationResult,
                             ObserverBank,
                             fi_statistics,
                             read_io_log,
                             read_training_dir,
)

__all__ = ["BankError", "IOLog", "IsolationResult", "ObserverBank", "fi_statistics",
           "read_io_log", "read_training_dir"]
