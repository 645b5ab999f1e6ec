// Reference logger for the .btlog tests (not part of staxbt): ticks a tree of BT.CPP built-in
// nodes with tickExactlyOnce() under BT.CPP's own FileLogger2. See expected.py.
#include <thread>
#include <filesystem>
#include "behaviortree_cpp/bt_factory.h"
#include "behaviortree_cpp/loggers/bt_file_logger_v2.h"
#include <iostream>
using namespace BT;
int main(int argc, char** argv) {
  BehaviorTreeFactory factory;
  factory.registerScriptingEnums<NodeStatus>();
  auto tree = factory.createTreeFromFile(std::filesystem::absolute(argv[1]));
  {
    FileLogger2 logger(tree, argv[2]);
    NodeStatus status; int ticks = 0;
    do { status = tree.tickExactlyOnce(); ticks++; } while (status == NodeStatus::RUNNING && ticks < 100);
    std::cout << toStr(status) << " " << ticks << "\n"; logger.flush(); std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
}
