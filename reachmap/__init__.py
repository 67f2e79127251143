"""reachmap: inverse-reachability maps and CAPM planning for mobile manipulators.

Importing the package has no side effects: it changes no environment variable, removes no
file and loads no library. Code that runs the compiled kernels calls
:func:`reachmap.runtime.configure` first (the CLI and the public entry points do).

Subpackages (each re-exports its public names):

* :mod:`reachmap.model`: the robot (URDF + TOML), its arm chain, collision geometry,
  symmetry, the built-in robots.
* :mod:`reachmap.constraints`: EPMC, NSV and occlusion, the paper's equations.
* :mod:`reachmap.ik`: compiled batch inverse kinematics.
* :mod:`reachmap.builder`: the map builder (the pipeline of passes) and the merge of maps.
* :mod:`reachmap.io`: the HDF5 map files.
* :mod:`reachmap.analysis`: problem types, independent validation of a map.
* :mod:`reachmap.planning`: CAPM and the baselines on the maps.
* :mod:`reachmap.viz`: figures.
* :mod:`reachmap.cli`: the ``reachmap`` command.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
