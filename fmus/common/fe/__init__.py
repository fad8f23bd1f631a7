"""The FE library shared by the FE catenaries (reference paper, sec. 3.1): see README.md."""
