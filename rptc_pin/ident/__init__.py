"""System identification: the nominal model and its uncertainty from measured logs (issue 23).

The modules, in the order ``rptc-pin identify`` uses them: ``logs`` (CSV, ROS 2 bag, npz) →
``filtering`` (zero phase, q̇ and q̈) → ``regressor`` (τ = Y π, base parameters) → ``fit`` (WLS,
physically consistent fit, uncertainty set) → ``export`` and ``report`` (DIR/…); ``identify``
chains them; ``excitation`` designs the trajectory to record; ``robots`` loads the robot to
identify; ``commands`` is the CLI. This file imports nothing, so the CLI's parser stays cheap.
"""

#: The ROS 2 topic of ``sensor_msgs/msg/JointState`` read from a bag unless ``--topic`` says otherwise.
DEFAULT_TOPIC = "/joint_states"

#: [Hz] the zero-phase low-pass cut-off of positions and efforts unless ``--cutoff`` says otherwise
#: (:mod:`.filtering`).
DEFAULT_CUTOFF = 10.0
