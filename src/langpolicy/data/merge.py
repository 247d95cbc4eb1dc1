"""Merging shard directories: verify each chunk, copy it atomically, record the assembly."""

from __future__ import annotations

import shutil
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from langpolicy.data.manifest import (
    Assembly,
    Manifest,
    args_of,
    assemble,
    check_args,
    check_chunk,
    check_physics,
    chunk_entry,
    chunk_files,
    chunk_path,
    load_manifest,
    prepare_dir,
    record_assembly,
    update_manifest,
)
from langpolicy.data.schema import DatasetError
from langpolicy.data.shards import ChunkInfo, atomic_write, read_chunk_info
from langpolicy.errors import InvalidInputError


def _copier(src: Path) -> Callable[[Path], object]:
    return lambda tmp: shutil.copyfile(src, tmp)


def merge(sources: Sequence[Path], out: Path) -> Assembly:
    """Copy the verified chunks of shard directories into `out` (same dataset arguments).

    Where two sources hold the same chunk, the one that attempted more seeds wins. Returns
    the assembly of `out`; if it is incomplete, `generate` with the same arguments (and no
    --shard) finishes it.
    """
    if not sources:
        raise InvalidInputError("merge needs at least one source directory")
    manifests = [load_manifest(Path(src)) for src in sources]
    args = args_of(manifests[0])
    for src, data in zip(sources, manifests, strict=True):
        check_args(Path(src), data, args)
        check_physics(Path(src), data)
    out = Path(out)
    prepare_dir(out, args)
    best: dict[int, ChunkInfo] = {}
    for src in [out, *map(Path, sources)]:
        for index, path in chunk_files(src).items():
            try:
                info = read_chunk_info(path, verify=True)
                check_chunk(args, index, info)
            except DatasetError as err:
                print(f"merge: skipping {err}", file=sys.stderr)
                continue
            if index not in best or info.seed_end > best[index].seed_end:
                best[index] = info
    final: dict[int, ChunkInfo] = {}
    for index, info in best.items():
        dest = chunk_path(out, index)
        if info.path != dest:
            atomic_write(dest, _copier(info.path))
        final[index] = read_chunk_info(dest)
    asm = assemble(args, final)

    def change(data: Manifest) -> None:
        for index, info in final.items():
            data["chunks"][f"{index:06d}"] = chunk_entry(info, out, "merge")
        data["shards"]["merge"] = {"status": "done", "sources": [str(s) for s in sources]}
        record_assembly(data, asm, out)

    update_manifest(out, change)
    return asm
