"""fem3d: 3D hexahedral finite-element reference model of a stimulus-bent rod.

Modules: :mod:`fem3d.mesh` (O-grid cylinder meshes), :mod:`fem3d.kernels`
(JAX element kernels and sparse assembly; importing it enables float64 in
JAX), :mod:`fem3d.static` (Newton solver), :mod:`fem3d.contact` (frictional
plane contact on the virtual circle), :mod:`fem3d.dynamics` (generalized-alpha
implicit dynamics), :mod:`fem3d.simulate` (run a scene: outputs, checkpoints,
ParaView fields), :mod:`fem3d.cli` (``stimroll fem``).  Import the submodules
directly; this package import itself loads nothing heavy.
"""
