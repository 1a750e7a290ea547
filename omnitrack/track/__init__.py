"""Multi-person tracking: the rotational-kinematics polar particle filter and the kalman-xy baseline."""
