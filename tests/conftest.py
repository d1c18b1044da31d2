import os
import sys

# Kernel tests run on PoCL's CPU device (pyopencl's test parametrisation reads this)
os.environ.setdefault("PYOPENCL_TEST", "portable")
sys.path.insert(0, os.path.dirname(__file__))
