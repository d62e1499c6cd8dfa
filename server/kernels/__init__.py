"""The server's compiled (numba) kernels: the only package that imports numba.

One rule: every kernel has a reference it must equal, and one test that says so.

==============  ===========================================================  ========  ==================
kernel          reference                                                    tol.      test
==============  ===========================================================  ========  ==================
fk.py           kinematics/fk.py forward_kinematics, sensor_spheres,         1e-12     test_fk.py
                volume_poses (numpy)
hand.py         kinematics/fk.py (whole-actor FK), numpy all-pairs gaps      1e-12 m   test_hand.py
ik.py           none kept (the solver is the kernel); its answers checked    1e-9      test_ik.py
                by kinematics/fk.py hand_center_pose
primitives.py   objects/primitives.py ``obj.query``                          1e-12 m   test_primitives.py
glove.py        server/live/mapping.py GloveMapping (plain Python)           1e-12     test_glove.py
live.py         server/live/fingers.py blocked_fingers, touching (numpy);    exact     test_live.py
                oracle tests/support/reference/fingers.py
==============  ===========================================================  ========  ==================

Tests are in tests/server/kernels/. Shared arithmetic (Rodrigues rotation, world → local, sphere gap) is written once in
:mod:`._blocks`. Entry points with many tables take ``typing.NamedTuple``\\ s of arrays
(``ArmTables``, ``IKParams``, ``ActorTables``, ``HandTables``, ``GroupTables``,
``WorldArrays``, ``SearchParams``, ``LiveTables``, ``GloveTables``), so two arrays of one
shape cannot be swapped silently. Their field types must stay fixed (int64 indices,
float64 values, Python int/float/bool scalars): another type is another compiled
specialization (tests/server/test_service_gloves.py checks none appears after warm-up).
A public function never switches between a kernel and its reference behind its caller:
the one dispatch by shape ("compiled for primitives, ``obj.query`` otherwise") is
``prehension.server.sensors.proximity``.
"""
