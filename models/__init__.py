"""models of spcoae-torch."""
