"""The report that reproduces the paper's scenarios S1..S4 on the batch simulator
(`theodolite-reproduce`), and its figures."""
