// A first-in first-out queue of at most `capacity` items between one
// producer thread and one consumer thread: Push waits while it is full, Pop
// while it is empty. Close() (either side) ends it: Push then refuses and
// Pop returns what is left, then nothing. What OnlineSlam::Run hands from
// the front end's thread to the graph's.
// Thread-safety: Push, Pop and Close may be called from any threads.
#ifndef FULLSLAM_SRC_SLAM_BOUNDED_QUEUE_H_
#define FULLSLAM_SRC_SLAM_BOUNDED_QUEUE_H_

#include <condition_variable>
#include <cstddef>
#include <deque>
#include <mutex>
#include <optional>
#include <utility>

namespace fullslam::internal {

template <class T>
class BoundedQueue {
 public:
  explicit BoundedQueue(std::size_t capacity) : capacity_(capacity > 0 ? capacity : 1) {}

  // False when the queue was closed (the item is dropped).
  bool Push(T item) {
    std::unique_lock<std::mutex> lock(mutex_);
    not_full_.wait(lock, [this] { return closed_ || items_.size() < capacity_; });
    if (closed_) return false;
    items_.push_back(std::move(item));
    not_empty_.notify_one();
    return true;
  }

  // The oldest item; none once the queue is closed and empty.
  std::optional<T> Pop() {
    std::unique_lock<std::mutex> lock(mutex_);
    not_empty_.wait(lock, [this] { return closed_ || !items_.empty(); });
    if (items_.empty()) return std::nullopt;
    std::optional<T> item(std::move(items_.front()));
    items_.pop_front();
    not_full_.notify_one();
    return item;
  }

  void Close() {
    const std::lock_guard<std::mutex> lock(mutex_);
    closed_ = true;
    not_full_.notify_all();
    not_empty_.notify_all();
  }

 private:
  const std::size_t capacity_;
  std::mutex mutex_;
  std::condition_variable not_full_, not_empty_;
  std::deque<T> items_;
  bool closed_ = false;
};

}  // namespace fullslam::internal

#endif  // FULLSLAM_SRC_SLAM_BOUNDED_QUEUE_H_
