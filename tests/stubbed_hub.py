"""Run an installed console command with the Hugging Face Hub stubbed at the network boundary:

    python tests/stubbed_hub.py <calls.json> lerobot-train --policy.push_to_hub=true ...

``HfApi``'s repo creation, uploads and tags, and the card validation (a POST), are replaced by fakes
that write every call, with the files each upload held and its README.md, to ``calls.json``.
"""

import json
import sys
from importlib.metadata import entry_points
from pathlib import Path
from types import SimpleNamespace

import huggingface_hub
from huggingface_hub import repocard


def main() -> None:
    record, command, *args = sys.argv[1:]
    calls = []

    def save() -> None:
        Path(record).write_text(json.dumps(calls, indent=1))

    def create_repo(self, repo_id, **kwargs):
        calls.append({"call": "create_repo", "repo_id": repo_id, **{k: str(v) for k, v in kwargs.items()}})
        save()
        return SimpleNamespace(repo_id=repo_id)

    def upload_folder(self, repo_id, folder_path, **kwargs):
        folder = Path(folder_path)  # a temporary folder, gone after the call
        readme = folder / "README.md"
        calls.append(
            {
                "call": "upload_folder",
                "repo_id": repo_id,
                "files": sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()),
                "readme": readme.read_text() if readme.is_file() else None,
                **{k: str(v) for k, v in kwargs.items()},
            }
        )
        save()
        return SimpleNamespace(oid="0" * 40, repo_url=SimpleNamespace(url=f"https://stub.hub/{repo_id}"))

    def create_tag(self, repo_id, **kwargs):
        calls.append({"call": "create_tag", "repo_id": repo_id})
        save()

    huggingface_hub.HfApi.create_repo = create_repo
    huggingface_hub.HfApi.upload_folder = upload_folder
    huggingface_hub.HfApi.create_tag = create_tag
    repocard.RepoCard.validate = lambda self, repo_type=None: None
    (entry,) = [e for e in entry_points(group="console_scripts") if e.name == command]
    sys.argv = [command, *args]
    sys.exit(entry.load()())


if __name__ == "__main__":
    main()
