"""Output folders, the data-root sandbox and JSON files: the file-system rules of every job.

:func:`prepare_output` is the one guard of every command that writes a folder of results
(curation, recorded demonstrations, the demo): the folder must be new or empty, and it never lies
inside an input or holds one.  :func:`inside_root` and :func:`refuse_outside` are the curator
node's sandbox: a path given by a remote caller, and every file a job opens or writes for it, is
resolved (symlinks too) and refused when it leaves ``root``; :func:`new_folder` names a job's own
output folder.  :func:`read_json` reads a JSON file that may come from anyone (a saved policy):
bounded in size and depth, every failure one :class:`ConfigError`.
"""

import json
import os
from pathlib import Path
import shutil
import time

from umanip_ros.core.errors import ConfigError


def prepare_output(out_dir, inputs=(), replace=False, hint=None):
    """Create the output folder ``out_dir`` and return it resolved.

    Parameters
    ----------
    out_dir : path
    inputs : sequence of paths
        What the job reads; the output may neither lie inside one nor contain one.
    replace : bool
        Empty a non-empty folder instead of refusing it.
    hint : str, optional
        Appended to the refusal of a non-empty folder (e.g. which option replaces it).

    Raises
    ------
    ConfigError
        The folder overlaps an input, or exists and is not empty (without ``replace``).
    """
    out = Path(out_dir).resolve()
    for source in inputs:
        source = Path(source).resolve()
        if out == source or source in out.parents or out in source.parents:
            raise ConfigError(f'output folder {out} overlaps the input {source}; '
                              'a job never writes into its input')
    if out.exists() and any(out.iterdir()):
        if not replace:
            raise ConfigError(f'output folder {out} exists and is not empty'
                              + (f'; {hint}' if hint else ''))
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    return out


def inside_root(root, value, name):
    """``value`` (absolute, or relative to ``root``) resolved; refused outside ``root``.

    ``name`` is the parameter the path came from, for the message.
    """
    path = Path(os.path.expanduser(value))
    path = (path if path.is_absolute() else Path(root) / path).resolve()
    if not path.is_relative_to(root):
        raise ConfigError(f'parameter {name!r}: {path} is outside data_root {root}; refused')
    return path


def refuse_outside(root, path):
    """``path`` resolved (symlinks too); a :class:`ConfigError` when it leaves ``root``.

    Every file a job opens for a remote caller goes through this right before it is opened, so
    that a symlink inside ``root`` cannot lead out of it.
    """
    path = Path(path)
    real = path.resolve()
    if not real.is_relative_to(Path(root).resolve()):
        shown = f'{path} (a link to {real})' if real != path.absolute() else str(real)
        raise ConfigError(f'{shown} is outside data_root {root}; refused')
    return real


def new_folder(parent, name, now=None):
    """A path ``<parent>/<name>_<YYYYmmdd_HHMMSS>`` that does not exist yet (``_2``, ... added)."""
    stamp = time.strftime('%Y%m%d_%H%M%S', time.localtime(now))
    path, k = Path(parent) / f'{name}_{stamp}', 2
    while path.exists():
        path, k = Path(parent) / f'{name}_{stamp}_{k}', k + 1
    return path


def write_json(path, data):
    """Write ``data`` as indented JSON, atomically (a reader never sees half a file)."""
    path = Path(path)
    tmp = path.with_suffix(path.suffix + '.tmp')
    tmp.write_text(json.dumps(data, indent=2) + '\n')
    tmp.replace(path)
    return path


def read_json(path, max_bytes):
    """The JSON value in the file ``path``, which may be hostile; at most ``max_bytes`` are read.

    Raises
    ------
    FileNotFoundError
        There is no such file (the caller says what it expected there).
    ConfigError
        It is not a regular file, is larger than ``max_bytes``, is not UTF-8 JSON, or is nested
        too deeply for the parser (Python's recursion limit); the message names the file.
    """
    path = Path(path)
    try:
        if not path.is_file() and path.exists():
            raise ConfigError(f'{path}: not a regular file')
        with open(path, 'rb') as f:
            data = f.read(max_bytes + 1)
    except FileNotFoundError:
        raise
    except OSError as err:
        raise ConfigError(f'{path}: cannot read it: {err}') from err
    if len(data) > max_bytes:
        raise ConfigError(f'{path}: larger than {max_bytes} bytes; refused')
    try:
        return json.loads(data.decode('utf-8'))
    # A JSONDecodeError is a ValueError, and so is an integer of more digits than Python
    # converts (4300 by default).
    except (UnicodeDecodeError, ValueError) as err:
        raise ConfigError(f'{path}: cannot read it as JSON: {err}') from err
    except RecursionError as err:
        raise ConfigError(f'{path}: cannot read it as JSON: nested too deeply') from err
