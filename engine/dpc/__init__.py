"""Dynamic pose correction: the correction cycles of the paper, on any robot link and tracker."""
