"""``fruitpipe models ACTION``: the shipped, pretrained models.

``install`` copies the models ``snakemake pretrain`` trained into models/ and writes a model
card beside each: what it learned from, with which settings and code, and how it scored on
seasons it did not learn from.
"""

NAME = "models"
HELP = "the shipped models: install pretrained models with their model cards"
