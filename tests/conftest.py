import os

# CPU-only test suite; keep XLA from grabbing every core of a shared 2-core machine twice over.
os.environ.setdefault("JAX_PLATFORMS", "cpu")
