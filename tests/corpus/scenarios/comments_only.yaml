# a scenario
# TODO
