"""Tables and plots rendered from the results database."""
