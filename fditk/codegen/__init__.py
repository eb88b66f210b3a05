"""Code generation: CasADi functions and the hand-written drivers in ``csrc/`` -> C ->
cached shared libraries."""
from fditk.codegen.build import (
                                 CodegenError,
                                 build_driver,
                                 build_library,
                                 cache_dir,
                                 compiled,
                                 compiler,
                                 generate_sources,
                                 python_step_module,
)

__all__ = ["CodegenError", "cache_dir", "compiler", "generate_sources", "build_library",
           "compiled", "build_driver", "python_step_module"]
