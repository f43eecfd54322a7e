def main(argv=None):
    print("hums")
