"""The rclpy-free foundation of the ACLD testbed.

``contract``: the names other tools rely on (topics, axes, units, treatments, laws, file
formats, the sample period). ``linsys``: the one state-space model type, its poles and
responses; ``sampling`` and ``reduction``: its discretizations, reductions and norms.
``errors``: the errors of this package. Nothing here imports rclpy or matplotlib.
"""
