"""The embedded dual-arm table: the stand-in for the paper's AgileX platform (4.1), see env."""
