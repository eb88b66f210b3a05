"""Reading logs and writing files: every log reader (CSV, Parquet, Feather, ROS bags) and
the one safe file writer."""
from fditk.io.arrow import write_robot_log
from fditk.io.bags import WrenchLog, bag_topics, read_bag_wrench, wrench_on_log
from fditk.io.columns import (
                           ColumnMap,
                           ColumnMappingError,
                           parse_columns,
                           rename_columns,
                           velocity_from_position,
)
from fditk.io.files import (
                           atomic_write,
                           check_output_path,
                           write_csv,
                           write_json,
                           write_text,
)
from fditk.io.iolog import (
                           IOLog,
                           check_io_log,
                           check_same_columns,
                           read_io_log,
                           read_training_dir,
)
from fditk.io.logs import (
                           LogFormatError,
                           RobotLog,
                           log_format,
                           log_joints,
                           read_robot_log,
                           read_table,
                           read_timed_table,
)

__all__ = ["LogFormatError", "RobotLog", "read_table", "read_timed_table", "read_robot_log",
           "log_joints", "check_output_path", "atomic_write", "write_csv", "write_json",
           "write_text", "IOLog", "read_io_log", "read_training_dir", "check_io_log",
           "check_same_columns", "log_format", "write_robot_log", "bag_topics",
           "read_bag_wrench", "wrench_on_log", "WrenchLog", "ColumnMap", "ColumnMappingError",
           "parse_columns", "rename_columns", "velocity_from_position"]
