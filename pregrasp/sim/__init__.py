"""Physics: execute a plan in MuJoCo and judge it; render pictures and videos.

Modules: `physics` (contact and solver settings applied to a copy of the scene model),
`execute` (`Phase`, `execute` → `ExecutionRecord`), `judge` (`judge` → `Verdict`),
`reference_plans` (hand-built grasps used as fixtures), `render` (offscreen images).
"""
