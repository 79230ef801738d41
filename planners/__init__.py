"""planners of spcoae-torch."""
