"""The only package that imports MuJoCo: assets, the object pool (plain data), the scene builder
and the simulator shell. Import the submodules directly; this file imports nothing."""
