"""The project's experiment commands, layered above the SRPNet policy: average precision
(``ppg-srpnet-ap``), the ablation of the paper's Table 1 (``ppg-srpnet-ablation``), the online study
(``ppg-benchmark``) and model publishing (``ppg-publish-policy``). LeRobot loads none of this."""
