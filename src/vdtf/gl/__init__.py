"""The OpenGL side of vdtf (moderngl, headless EGL).

Everything that imports moderngl lives in this package; the numpy modules never import it.
"""

from .context import GLUnavailableError, create_context
from .shaders import ShaderError, load_source, program

__all__ = ["GLUnavailableError", "ShaderError", "create_context", "load_source", "program"]
