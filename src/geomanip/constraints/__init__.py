"""geomanip.constraints: constraint descriptions → typed relations → cost terms of the pose.

* :mod:`~geomanip.constraints.relations` — ``parse_relation(constraint)`` /
  ``parse_description(text, refs)`` → a typed relation
  (:mod:`~geomanip.constraints.relation_types`); ``RelationError`` lists what is supported.
* :mod:`~geomanip.constraints.units` — lengths, angles and their bands ("around 20 cm").
* :mod:`~geomanip.constraints.compile` — ``compile_stage(stage, clouds, start_pose, grasped)``
  → ``CompiledStage`` (sub-goal and path :class:`~geomanip.constraints.term.CostTerm` s with
  exact gradients and a ``tolerance`` each).
* cost families — :mod:`~geomanip.constraints.angle` (parallel / perpendicular),
  :mod:`~geomanip.constraints.position` (sides, distances, reach, colinear, intersect),
  :mod:`~geomanip.constraints.motion` (rotate, orbit, move towards / away);
  :mod:`~geomanip.constraints.smooth` (the smoothing), :mod:`~geomanip.constraints.kinematics`
  (pose → world features and the chain rule back), :mod:`~geomanip.constraints.vec3`
  (plain-float 3-vectors for the hot path).
* :mod:`~geomanip.constraints.code_terms` — cost-code mode: model-written cost functions run in
  the sandbox as cost terms (finite-difference gradients), and
  ``compile_stage_with_fallback`` (typed, auto or code).
"""
