import os

# Headless by default: no window, no audio device, no matplotlib GUI.
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")
# Compile kernels at the first brain, as before background warm-up: tests that drive a
# learner for thousands of steps would otherwise run them as plain Python meanwhile.
os.environ.setdefault("NAVBOT_WARMUP", "now")
