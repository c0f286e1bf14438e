"""Dataset tooling of ppg-lerobot: labelling recorded interaction logs, splits, cards and Hub publishing.

(A package named ``datasets`` would shadow Hugging Face ``datasets``; this one is ``ppg_datasets``.)
"""
