"""The robot model: URDF text → validated Pinocchio model (:mod:`.robot`), inertias, meshes, the model pair
(:mod:`.model_pair`) and the compiled rigid-body terms (:mod:`.rbd`).

The subpackage imports nothing here: modules are imported where they are used.
"""
