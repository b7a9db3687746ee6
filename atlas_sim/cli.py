import sys
print("cli stub", sys.argv)
