import sys

from spider.cli.main import main

sys.exit(main())
