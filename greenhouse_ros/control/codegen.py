"""CasADi functions as compiled C, cached by content, with the VM as the fallback.

`compiled(function)` generates C for a CasADi Function, compiles it with the system compiler
into a shared library and loads it with `casadi.external`; the library lands in
GREENHOUSE_ROS_CACHE/codegen (default ~/.cache/greenhouse_ros/codegen) under a hash of the
function's serialised form, the CasADi version, the compiler flags and the CPU, so a changed
checkpoint or setting builds a new one and an unchanged one loads at once. Without a
compiler, or when the build fails, it logs why and returns the function as it was.
"""

from __future__ import annotations

import hashlib
import logging
import os
from pathlib import Path
import platform
import shutil
import subprocess
import sys
import tempfile

import casadi as ca

LOG = logging.getLogger(__name__)
FLAGS = ('-O3', '-march=native', '-fPIC', '-shared')
"""-O3 for this CPU: GRU24's functions compile in about 2 minutes here and its step then takes
0.78-0.92 of the VM's (README); at -O1 (40 s) the step was slower than in the VM."""


def cache_base() -> Path:
    """Where compiled artefacts live: GREENHOUSE_ROS_CACHE, else ~/.cache/greenhouse_ros
    (also the l4casadi builds')."""
    return Path(os.environ.get('GREENHOUSE_ROS_CACHE',
                               Path.home() / '.cache' / 'greenhouse_ros'))


def cache_root() -> Path:
    return cache_base() / 'codegen'


def compiler() -> str | None:
    """The C compiler: $CC, else cc or gcc on the PATH; None when there is none."""
    for candidate in (os.environ.get('CC'), 'cc', 'gcc'):
        if candidate and shutil.which(candidate):
            return candidate
    return None


def library_key(function: ca.Function) -> str:
    """Hash of what the library depends on: the function, CasADi, the flags and the CPU
    (-march=native code may not run on another)."""
    text = '\n'.join([function.serialize(), ca.CasadiMeta.version(), ' '.join(FLAGS),
                      platform.machine(), _cpu_model()])
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _cpu_model() -> str:
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                return line
    except OSError:
        pass
    return platform.processor()


def compiled(function: ca.Function) -> ca.Function:
    """`function` as compiled C from the cache (built on first use), or itself."""
    name = function.name()
    library = cache_root() / f'{name}-{library_key(function)}.so'
    if not library.is_file():
        cc = compiler()
        if cc is None:
            LOG.warning('codegen: no C compiler ($CC, cc, gcc); %s runs in the CasADi VM', name)
            return function
        library.parent.mkdir(parents=True, exist_ok=True)
        print(f'codegen: compiling {name} into {library} (once; minutes for a network MPC)',
              file=sys.stderr)
        with tempfile.TemporaryDirectory(dir=library.parent) as tmp:
            source = Path(tmp) / f'{name}.c'
            generator = ca.CodeGenerator(source.name, {'with_header': False})
            generator.add(function)
            generator.generate(f'{tmp}/')
            built = Path(tmp) / library.name
            result = subprocess.run([cc, *FLAGS, str(source), '-o', str(built), '-lm'],
                                    capture_output=True, text=True)
            if result.returncode != 0:
                LOG.warning('codegen: %s failed to compile (%s); it runs in the CasADi VM',
                            name, result.stderr.strip()[:500])
                return function
            os.replace(built, library)   # atomic: a concurrent build never sees half a file
    return ca.external(name, str(library))
