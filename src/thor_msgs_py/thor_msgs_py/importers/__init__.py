"""``thor-import``: real flight logs in, project recordings out (docs/import.md).

Formats, one module each: :mod:`.ulog` (PX4 ULog through pyulog), :mod:`.rosbag` (ROS 2
bags of other stacks, foreign schemas decoded from the bag), :mod:`.tabular` (.mat and
CSV). What a source's fields mean is a mapping file (:mod:`.mapping`); the pipeline is
:mod:`.core`; the command line :mod:`.cli`.
"""
from thor_msgs_py.importers.core import ImportResult, import_log
from thor_msgs_py.importers.mapping import ImportFailure, Mapping, builtin_names, load_mapping

__all__ = ["ImportFailure", "ImportResult", "Mapping", "builtin_names", "import_log", "load_mapping"]
