"""Ray-traced scenes as the propagation environment: Sionna RT finds the paths, nfsim their per-element response.

:func:`trace` places a base station in a scene (a Sionna RT built-in such as
``simple_street_canyon``, or a Mitsuba XML file), traces with one antenna per end from the array's
centre to UE positions, and returns each position's paths as a
:class:`~nfsim.physics.paths.PathSet` in the base station's frame: the line of sight when it is not
occluded, and the specular reflections up to ``max_depth``, each with its coefficient relative to
free space and its reflecting planes, from which :func:`~nfsim.physics.paths.path_channel` gives every
element its exact spherical wave (image sources). Traces are cached on disk, keyed by the scene's
files, the placement, the positions and the solver settings, so that studies and Dask workers
re-use them.

Sionna RT is an optional dependency: ``pip install -e '.[rt]'``. On the CPU it runs through
Dr.Jit's LLVM backend, which needs LLVM's shared library (16 or newer): :func:`find_llvm` finds it
or says in one line how to install it.
"""

from .sionna_rt import (SCENE_NAMES, Environment, Placement, ScenePaths, TraceSettings, check_placement, crossing,
                        find_llvm,
                        is_traced, sionna_available, trace, trace_cache_dir)

__all__ = ["Environment", "Placement", "ScenePaths", "TraceSettings", "SCENE_NAMES", "check_placement", "crossing",
           "find_llvm",
           "is_traced", "sionna_available", "trace", "trace_cache_dir"]
