"""Rendering: GGUI (Vulkan) drawing shared with the live window, and offscreen frames for `run`."""
