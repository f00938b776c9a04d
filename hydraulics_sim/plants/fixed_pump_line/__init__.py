"""A fixed-displacement pump on a line volume with a throttle and a relief valve
(``plant.py``): the smallest plant, for the sim node's contract tests."""
