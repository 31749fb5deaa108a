"""The assembly task: configuration, kinematics, scene, rewards, the env and the scripted expert.

``config`` and ``kinematics`` need no MuJoCo; ``scene``, ``assembly`` (the env) and ``expert`` do.
"""
