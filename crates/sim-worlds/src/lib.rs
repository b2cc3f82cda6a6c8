//! Scenes, sensors, the renderer and the task environments built on them (issue #7).
