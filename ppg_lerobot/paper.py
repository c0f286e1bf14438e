"""The paper this project implements, as dataset and model cards cite it."""

PROJECT_URL = "https://sites.google.com/view/pushpastgreen/"
PAPER = "Zhang & Gupta, Push Past Green: Learning to Look Behind Plant Foliage by Moving It, CoRL 2023"
CITATION = """@inproceedings{zhang2023pushpastgreen,
  title     = {Push Past Green: Learning to Look Behind Plant Foliage by Moving It},
  author    = {Zhang, Xiaoyu and Gupta, Saurabh},
  booktitle = {Conference on Robot Learning (CoRL)},
  year      = {2023}
}"""
