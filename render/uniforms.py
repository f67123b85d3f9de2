"""Shader uniforms set without a location look-up per call.

pyrender's ``ShaderProgram.set_uniform`` asks GL for the uniform's location on every call (about
220 calls per composed frame of a character); :func:`cache_uniform_locations` gives one program
a ``set_uniform`` that asks once per name and program, with the same value handling (NumPy
vectors and matrices, Python floats, ints and bools; unknown names are ignored, as pyrender does).
"""

from __future__ import annotations

import numpy as np
from OpenGL import GL

_VECTORS = {
    (1, "f"): GL.glUniform1fv, (2, "f"): GL.glUniform2fv, (3, "f"): GL.glUniform3fv, (4, "f"): GL.glUniform4fv,
    (1, "i"): GL.glUniform1iv, (2, "i"): GL.glUniform2iv, (3, "i"): GL.glUniform3iv, (4, "i"): GL.glUniform4iv,
    (1, "u"): GL.glUniform1uiv, (2, "u"): GL.glUniform2uiv, (3, "u"): GL.glUniform3uiv, (4, "u"): GL.glUniform4uiv,
}
_MATRICES = {
    (2, 2): GL.glUniformMatrix2fv, (3, 3): GL.glUniformMatrix3fv, (4, 4): GL.glUniformMatrix4fv,
    (2, 3): GL.glUniformMatrix2x3fv, (3, 2): GL.glUniformMatrix3x2fv, (2, 4): GL.glUniformMatrix2x4fv,
    (4, 2): GL.glUniformMatrix4x2fv, (3, 4): GL.glUniformMatrix3x4fv, (4, 3): GL.glUniformMatrix4x3fv,
}


def _set(loc: int, value, unsigned: bool) -> None:
    if isinstance(value, np.ndarray):
        if value.ndim == 1:
            if unsigned or np.issubdtype(value.dtype, np.unsignedinteger):
                kind, value = "u", value.astype(np.uint32)
            elif np.issubdtype(value.dtype, np.integer):
                kind, value = "i", value.astype(np.int32)
            else:
                kind, value = "f", value.astype(np.float32)
            _VECTORS[(value.shape[0], kind)](loc, 1, value)
        else:
            _MATRICES[value.shape](loc, 1, GL.GL_TRUE, np.ascontiguousarray(value, np.float32))
    elif isinstance(value, bool | int):
        (GL.glUniform1ui if unsigned else GL.glUniform1i)(loc, int(value))
    elif isinstance(value, float):
        GL.glUniform1f(loc, value)
    else:
        raise TypeError(f"uniform value of type {type(value).__name__}")


def cache_uniform_locations(program) -> None:
    """Give pyrender ``program`` a ``set_uniform`` that looks each location up once (per name and
    GL program: a recompiled program looks them up again)."""
    locations: dict[tuple[int, str], int] = {}

    def set_uniform(name: str, value, unsigned: bool = False) -> None:
        key = (program._program_id, name)
        loc = locations.get(key)
        if loc is None:
            loc = locations[key] = int(GL.glGetUniformLocation(program._program_id, name))
        if loc != -1:
            _set(loc, value, unsigned)

    program.set_uniform = set_uniform
