import os

# Headless by default: no window, no audio device, no matplotlib GUI.
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")
# Compile kernels at the first brain, as before background warm-up: tests that drive a
# learner for thousands of steps would otherwise run them as plain Python meanwhile.
os.environ.setdefault("NAVBOT_WARMUP", "now")


def pytest_collection_modifyitems(config, items):
    # the slow tests first (a stable sort keeps the rest in order): with the two xdist
    # workers taking tests in collection order, a long test collected last leaves one
    # worker idle while the other finishes it
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
