"""Unitree G1 side of DiscoForcing: model, SMPL->G1 retargeting (mink), 50 Hz resampling,
MuJoCo simulation (PD at 200 Hz, or the learned TWIST2 tracker at 1 kHz), metrics, a live thread and viewer helpers.

Public API (import from the submodules):

- ``robot.model``: ``load_g1() -> G1`` (MjModel, ``joint_names``, limits, torque limits,
  armature, kp/kd), ``load_model()``, ``JOINT_NAMES``, ``tpose_qpos()``.
- ``robot.frames``: ``yup_to_zup``, ``zup_to_yup``, ``rotation_yup_to_zup`` and friends —
  the only y-up <-> z-up conversion.
- ``robot.retarget``: ``Retargeter(offsets=...)``, ``.step(joints, rotations) -> qpos (36,)``,
  ``.last`` (``FrameInfo`` flags and residuals), ``RetargetConfig``.
- ``robot.resample``: ``StreamingResampler.push(q30) -> [q50, ...]``, ``resample_offline``.
- ``robot.sim``: ``G1Sim(mode)``, ``.step(ref_qpos)``, ``.delay_s``, ``Policy``, ``Action``,
  ``InverseDynamicsPolicy`` (default, ``"id"``), ``PDReferencePolicy`` (``"pd"``),
  ``GravityCompPDPolicy``, ``POLICIES``, ``DEFAULT_POLICY``.
- ``robot.twist2``: ``Twist2Policy`` (``"twist2"``: the learned TWIST2 whole-body tracker, ONNX via
  onnxruntime, on its own MJCF ``load_twist2_g1()`` at 1 kHz; ``OuterLoop`` position/heading
  feedback; ``standing_pose`` for fall recovery; ``Twist2Error`` for a missing/malformed ONNX).
- ``robot.controllers``: ``Controller(policy, harness)``, ``parse_controller("twist2")`` (the
  reports' and the CLI's ``--policy NAME[:harness|:no-harness]``).
- ``robot.metrics``: ``RobotMetrics`` (definitions in its docstring).
- ``robot.run``: ``retarget_motion(motion)``, ``run_robot(motion, mode) -> RobotResult``,
  ``simulate_reference(ref, mode)``, ``LiveRobot``.
- ``robot.visual``: ``g1_visual_meshes()``, ``body_poses_yup(data)``, ``G1Poser``.
- ``robot.bench``: ``bench_robot(seconds) -> dict``, ``compare_trackers``; ``robot.synthetic``: ``dance_motion``.
- ``robot.report``: ``robot_report(corpus, split, out_dir)`` (``discoforcing robot report``).
- ``robot.reference``: the 50 Hz reference file (``save_reference``, ``load_reference``,
  ``reference_beside``), ``play_reference(path, mode)``, ``ReferencePlayer`` (live, on a playhead).
- ``robot.g1moves``: ``import_g1moves(src, out)`` (G1 Moves real dance: reference + SMPL body,
  ``discoforcing data import-g1moves``); ``robot.smpl_fit``: ``g1_kinematics(qpos)``,
  ``fit_smpl(qpos) -> SMPLFit``; ``robot.human_physics``: ``physics_report``
  (``discoforcing robot human``); ``robot.human_sheet``: ``contact_sheet``.
"""
