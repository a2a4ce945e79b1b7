"""The rule for the output folders of ``ispace run --out`` and ``ispace snapshot --out``.

A folder that does not exist or is empty is written; a non-empty one holds an earlier
result, which is kept unless ``--overwrite`` is given (then the files of the same names are
replaced and any other file is left as it is). A path that is a file is never written.
Bags (``ispace record OUT``, ``--record``) are stricter: they must not exist at all.
"""

from __future__ import annotations

from pathlib import Path


class OutputExistsError(ValueError):
    """An output path that must not be written; the message names it and says why."""


def check_output_folder(path: Path | str, *, overwrite: bool, option: str = '--out') -> Path:
    """``path`` when it may be written as a results folder (nothing is created here).

    :param option: the command-line option named in the message.
    :raises OutputExistsError: ``path`` is a file (or a broken link), or a non-empty folder
        and ``overwrite`` is false.
    """
    out = Path(path)
    if out.is_symlink() and not out.exists():
        raise OutputExistsError(f'{option} {out}: a broken symbolic link: not writing there')
    if out.exists() and not out.is_dir():
        raise OutputExistsError(f'{option} {out}: exists and is not a folder')
    if out.is_dir() and not overwrite:
        try:
            used = next(out.iterdir(), None) is not None
        except OSError as exc:
            raise OutputExistsError(f'{option} {out}: cannot read the folder: {exc}') from exc
        if used:
            raise OutputExistsError(
                f'{option} {out}: the folder exists and is not empty (an earlier result?): '
                'not overwriting it; choose another folder or give --overwrite')
    return out
